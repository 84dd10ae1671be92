"""repro/probes/demo_dispatch.py: a recording compared with another says which arrays differ, in how
many episodes, from which step and by how much; NaNs in the same places are no difference."""

import shutil

import numpy as np
import pytest

from srg.data.demos import read_manifest, record_demos

from conftest import SMALL_IMAGE, load_repro_script


@pytest.fixture(scope="module")
def dispatch():
    return load_repro_script("demo_dispatch")


def test_a_changed_pixel_and_a_changed_shape_are_placed_and_measured(tmp_path, dispatch):
    first, second = tmp_path / "first", tmp_path / "second"
    record_demos("pickbig", "mujoco", 2, first, image_size=SMALL_IMAGE, progress=False)
    shutil.copytree(first, second)
    assert dispatch.array_differences(first, second) == {}  # grasp_boxes hold NaNs where no grasp is seen

    rows = read_manifest(second)
    path = second / rows[1]["file"]
    with np.load(path) as episode:
        arrays = dict(episode)
    rgb = arrays["front_rgb"].copy()
    rgb[3, 5, 7, 1] = rgb[3, 5, 7, 1] + np.uint8(3) if rgb[3, 5, 7, 1] < 250 else rgb[3, 5, 7, 1] - np.uint8(3)
    arrays["front_rgb"] = rgb
    arrays["action"] = arrays["action"][:-1]
    np.savez(path, **arrays)

    differ = dispatch.array_differences(first, second)
    assert set(differ) == {"front_rgb", "action"}
    total = sum(np.load(first / r["file"])["front_rgb"].size for r in rows)
    assert differ["front_rgb"] == {"episodes": 1, "first_step": 3, "max_abs": 3.0, "values_differing": 1,
                                   "values": total}
    assert differ["action"]["episodes"] == 1 and len(differ["action"]["shapes"]) == 1
    # against another machine's record of the first recording, by episode digest
    recorded = load_repro_script("demo_digest").demo_set_digest(first)
    assert dispatch.against_record(first, recorded) == "2 of 2 episodes the same"
    assert dispatch.against_record(second, recorded) == "1 of 2 episodes the same"


def test_every_setting_moves_something_and_the_control_moves_nothing(dispatch):
    assert dispatch.SETTINGS["default"][0] == {}
    assert all(env for name, (env, _) in dispatch.SETTINGS.items() if name != "default")
    # an AVX2 CPU's paths: OpenBLAS's as in its own setting, and numpy's too
    assert dispatch.SETTINGS["openblas_haswell"][0].items() <= dispatch.SETTINGS["as_avx2"][0].items()


def test_an_unknown_record_to_compare_against_is_refused(tmp_path, dispatch, monkeypatch, capsys):
    monkeypatch.setattr(dispatch, "recorded_sets", lambda layout: [("mujoco", "pickbig", tmp_path)])
    monkeypatch.setattr("sys.argv", ["demo_dispatch.py", "--root", str(tmp_path), "--checkout", str(tmp_path),
                                     "--against-record", "1999-01-01T00:00:00"])
    with pytest.raises(SystemExit) as exit_:
        dispatch.main()
    assert exit_.value.code == 2 and "no record at 1999-01-01T00:00:00" in capsys.readouterr().err
