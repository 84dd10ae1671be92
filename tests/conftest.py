import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import numpy as np
import pytest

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


def reset_to(backend, task, seed, q=HOME_Q, settle=100):
    state = task.initial_state(seed)
    backend.reset(q, MAX_FINGER_WIDTH, state.object_poses)
    backend.set_joint_targets(q, MAX_FINGER_WIDTH)
    backend.step(settle)
    return state


def run_expert(env, seed, expert_cls=None, **expert_kwargs):
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    expert = expert_cls(env.task, rng, **expert_kwargs) if expert_cls else env.task.expert(rng, **expert_kwargs)
    expert.reset(env.backend)
    while True:
        _, _, terminated, truncated, info = env.step(expert.act(env.backend))
        if terminated or truncated:
            return info
