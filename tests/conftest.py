from srg.blas import pin_kernels

pin_kernels()  # before numpy loads, as in an `srg` command (`import srg` does it; said here so it stays first)

import numpy as np  # noqa: E402
import pytest

from srg.context import RunContext
from srg.sim import SIMULATORS, make_backend
from srg.sim.robot import HOME_Q, MAX_FINGER_WIDTH
from srg.tasks import TASKS

SMALL_IMAGE = (60, 80)  # (H, W): enough pixels for geometry checks, cheap to render


@pytest.fixture(scope="session", params=SIMULATORS.names())
def sim_name(request):
    return request.param


@pytest.fixture(scope="session")
def pickbig_backends():
    """One PickBig backend per simulator, shared by the tests that only read from them."""
    task = TASKS.get("pickbig")
    backends = {s: make_backend(s, task.scene(160, 120)) for s in SIMULATORS.names()}
    yield backends
    for b in backends.values():
        b.close()


def process_group_gone(pgid: int, within: float) -> bool:
    """Whether every process of the group `pgid` (a command started with start_new_session=True,
    and all it started) has exited within `within` seconds."""
    import os
    import time

    deadline = time.time() + within
    while True:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        if time.time() > deadline:
            return False
        time.sleep(0.2)


def load_repro_script(name: str):
    """A script of repro/ (a tool) or repro/probes/ as a module, for the tests of its functions,
    with its folder on the import path as `python repro/[probes/]<name>.py` has it (a script may
    import another's functions)."""
    import importlib.util
    import sys
    from pathlib import Path

    repro = Path(__file__).resolve().parents[1] / "repro"
    folder = repro if (repro / f"{name}.py").exists() else repro / "probes"
    if str(folder) not in sys.path:
        sys.path.append(str(folder))
    path = folder / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # where a dataclass of the script looks its module up, as for an import
    spec.loader.exec_module(module)
    return module


def reset_to(backend, task, seed, q=HOME_Q, settle=100):
    state = task.initial_state(seed)
    backend.reset(q, MAX_FINGER_WIDTH, state.object_poses)
    backend.set_joint_targets(q, MAX_FINGER_WIDTH)
    backend.step(settle)
    return state


def blank_row(**fields) -> dict:
    """A valid episodes.csv row (a failed PickBig DP episode of the smoke preset at 100 ms, every
    count zero), with `fields` over it."""
    from srg.store import EPISODE_FIELDS

    return {f: "0" for f in EPISODE_FIELDS} | {"task": "pickbig", "sim": "mujoco", "train_sim": "mujoco",
                                               "variant": "dp", "preset": "smoke", "split": "test",
                                               "exposure_ms": "100", "end_reason": "time_limit",
                                               "checkpoint": "abc"} | fields


def run_expert(env, seed, expert_cls=None, **expert_kwargs):
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    expert = expert_cls(env.task, rng, **expert_kwargs) if expert_cls else env.task.expert(rng, **expert_kwargs)
    expert.reset(env.backend, env.initial_state.target)
    while True:
        _, _, terminated, truncated, info = env.step(expert.act(env.backend))
        if terminated or truncated:
            return info


def train_toy_models(task: str, demos, task_dir) -> dict:
    """Toy perception models (2 steps) in task_dir/perception and every variant trained at the
    smoke preset on `demos` into task_dir/<variant>; returns each variant's training summary."""
    from srg.perception.frames import load_frames
    from srg.perception.train import train_depth, train_grasp
    from srg.presets import PRESETS
    from srg.train import train_policy
    from srg.variants import VARIANTS

    toy = dict(steps=2, batch=2, lr=1e-3, width=4, augment_prob=0.5, progress=False)
    train_depth(load_frames(demos, "train", 0.5, every=3), task_dir / "perception", **toy)
    train_grasp(load_frames(demos, "train", 0.5, cameras=("front",), every=3), task_dir / "perception", **toy)
    return {name: train_policy(task, "mujoco", VARIANTS.get(name), RunContext.of(PRESETS.get("smoke")),
                               out=task_dir / name, demo_dir=demos, progress=False) for name in VARIANTS.names()}


@pytest.fixture(scope="session")
def smoke_models(tmp_path_factory):
    """A root with runs/smoke/mujoco/pickbig/: toy perception models and every variant trained
    at the smoke preset on two demos (in demos/). Tests that change files copy what they change."""
    from srg.data.demos import record_demos

    root = tmp_path_factory.mktemp("smoke_models")
    demos = root / "demos"
    record_demos("pickbig", "mujoco", 2, demos, image_size=SMALL_IMAGE, progress=False)
    train_toy_models("pickbig", demos, root / "runs" / "smoke" / "mujoco" / "pickbig")
    return root
