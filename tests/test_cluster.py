"""The Ray backend of the sweep (srg/cluster.py): on a local Ray it writes the rows the local
spawn pool writes for the same seeds; bad inputs get their errors."""

import builtins

import pytest

from srg.cluster import ClusterError, check_backend, import_ray
from srg.context import RunContext
from srg.eval import sweep
from srg.presets import PRESETS
from srg.store import read_rows

SMOKE = PRESETS.get("smoke")
TIMING_FIELDS = {"wall_seconds"}


def rows_by_cell(path):
    return {(r["exposure_ms"], r["trial"]): {k: v for k, v in r.items() if k not in TIMING_FIELDS}
            for r in read_rows(path)}


@pytest.fixture(scope="module")
def local_ray():
    from srg.cluster import connect

    pytest.importorskip("ray")
    ray, started = connect(num_cpus=2)  # as `srg eval --backend ray` starts one
    yield ray
    if started:
        ray.shutdown()


def test_ray_rows_equal_the_local_pools(smoke_models, local_ray):
    once = dict(exposures=[100], trials=2, workers=2, progress=False)
    local = sweep("pickbig", "mujoco", "graspprompt", RunContext.of(SMOKE, smoke_models), out=smoke_models / "local.csv", **once)
    on_ray = sweep("pickbig", "mujoco", "graspprompt", RunContext.of(SMOKE, smoke_models), out=smoke_models / "ray.csv",
                   backend="ray", **once)
    assert local["ran"] == on_ray["ran"] == 2 and on_ray["backend"] == "ray"
    assert rows_by_cell(smoke_models / "ray.csv") == rows_by_cell(smoke_models / "local.csv")
    # the Ray sweep resumes from its own rows like the local one
    again = sweep("pickbig", "mujoco", "graspprompt", RunContext.of(SMOKE, smoke_models), out=smoke_models / "ray.csv",
                  backend="ray", **once)
    assert again["ran"] == 0 and again["already_done"] == 2
    assert local_ray.is_initialized()  # a session the caller started is left running


def test_a_local_ray_runs_its_actors_at_normal_priority(local_ray):
    @local_ray.remote(num_cpus=1)
    def niceness():
        import os

        return os.nice(0)

    assert local_ray.get(niceness.remote()) == 0


def test_an_unknown_backend_is_an_error():
    with pytest.raises(ValueError, match="--backend must be one of"):
        check_backend("slurm")


def test_a_missing_ray_says_how_to_install_it(monkeypatch):
    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ClusterError, match=r"pip install -e '\.\[cluster\]'"):
        import_ray()


def test_a_local_ray_srg_starts_asks_its_clients_for_a_token(monkeypatch, local_ray):
    import os

    from srg.cluster import connect

    # its servers listen on this machine's network address: without the token, anyone who
    # reaches it could run code; the Ray the fixture started through srg requires it
    assert local_ray.is_initialized() and os.environ.get("RAY_AUTH_MODE", "token") == "token"
    local_ray.shutdown()
    try:
        monkeypatch.setenv("RAY_AUTH_MODE", "disabled")
        with pytest.raises(ClusterError, match="RAY_AUTH_MODE=disabled: srg starts a local Ray only with token"):
            connect(num_cpus=1)
    finally:
        monkeypatch.delenv("RAY_AUTH_MODE")
        connect(num_cpus=2)  # the module's other tests go on with a local Ray


def test_address_without_the_ray_backend_is_an_error(capsys):
    from srg.cli import main

    assert main(["eval", "--task", "pickbig", "--sim", "mujoco", "--variant", "dp", "--preset", "smoke",
                 "--address", "auto"]) == 2
    assert "--address names a Ray cluster" in capsys.readouterr().err


def _spec(root, image_size=(60, 80)):
    from srg.rollout import ModelSpec

    task = root / "runs" / "smoke" / "mujoco" / "pickbig"
    return ModelSpec("pickbig", "mujoco", "mujoco", "dp", "smoke", "test", str(task / "dp" / "checkpoint.pt"),
                     str(task / "perception"), image_size, ("cpu",), 20)  # 2 s episodes, as the smoke preset's


def test_actors_that_cannot_start_stop_the_sweep_with_a_named_error(smoke_models, local_ray):
    from srg.cluster import run_cells_ray
    from srg.context import EvalError

    written = []
    with pytest.raises(EvalError, match="Ray actors died"):  # no actor can build its renderer
        run_cells_ray(_spec(smoke_models, (-1, -1)), [(100.0, 0)], 1, lambda *a: written.append(a))
    assert written == []


def test_an_episode_that_raises_on_ray_is_retried_then_named(smoke_models, local_ray):
    from srg.cluster import run_cells_ray
    from srg.context import MAX_TRIALS, EvalError

    written = []
    with pytest.raises(EvalError, match=f"trial {MAX_TRIALS} failed 2 times on Ray"):
        run_cells_ray(_spec(smoke_models), [(100.0, 0), (100.0, MAX_TRIALS)], 1, lambda *a: written.append(a))
    assert [(e, t) for e, t, _ in written] == [(100.0, 0)]  # the good episode is reported before the stop
