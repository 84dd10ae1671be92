import pytest

from srg.registry import Registry, UnknownNameError
from srg.sim import SIMULATORS
from srg.tasks import TASKS


def test_register_get_names():
    r = Registry("widget")
    r.register("a", 1)
    r.register_lazy("b", lambda: 2)
    assert r.names() == ["a", "b"]
    assert r.get("a") == 1 and r.get("b") == 2
    assert "a" in r and "c" not in r


def test_unknown_name_lists_valid_ones():
    with pytest.raises(UnknownNameError) as e:
        TASKS.get("pickhuge")
    assert "pickbig" in str(e.value) and "pickhuge" in str(e.value)
    with pytest.raises(UnknownNameError) as e:
        SIMULATORS.get("gazebo")
    assert "mujoco" in str(e.value) and "pybullet" in str(e.value)


def test_duplicate_registration_is_an_error():
    r = Registry("widget")
    r.register("a", 1)
    with pytest.raises(ValueError):
        r.register("a", 2)


def test_lazy_entries_do_not_import_engines():
    import subprocess
    import sys

    code = ("import sys; from srg.sim import SIMULATORS; from srg.tasks import TASKS; SIMULATORS.names(); "
            "TASKS.get('pickbig'); print('mujoco' in sys.modules, 'pybullet' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120).stdout
    assert out.split() == ["False", "False"]
