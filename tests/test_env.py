import numpy as np
import pytest

import srg
from srg.sim.robot import top_down_quat
from srg.registry import UnknownNameError

from conftest import SMALL_IMAGE


def test_observation_contents(sim_name):
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE, exposure_ms=100)
    try:
        obs, info = env.reset(seed=4)
        assert obs["front_rgb"].shape == (*SMALL_IMAGE, 3) and obs["wrist_rgb"].dtype == np.uint8
        assert obs["front_depth"].shape == SMALL_IMAGE
        assert np.isclose(np.linalg.norm(obs["ee_pose"][3:]), 1.0, atol=1e-5)
        assert obs["gripper"][0] == pytest.approx(0.08, abs=2e-3)
        assert obs["task_prompt"] == "pick up the bigger block"
        assert info["placement"] == "big_near_left" and info["seed"] == 4
        assert env.observation_space.contains(obs)
    finally:
        env.close()


def test_bad_action_and_names_are_errors():
    env = srg.make_env("pickbig", "mujoco", image_size=SMALL_IMAGE)
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="8 finite"):
            env.step(np.zeros(7))
        with pytest.raises(ValueError):
            env.step(np.full(8, np.nan))
    finally:
        env.close()
    with pytest.raises(UnknownNameError, match="pickbig"):
        srg.make_env("pick_everything", "mujoco")
    with pytest.raises(UnknownNameError, match="pybullet"):
        srg.make_env("pickbig", "isaac")
    with pytest.raises(ValueError, match="exposure"):
        srg.make_env("pickbig", "mujoco", exposure_ms=2000)


def test_pose_actions_move_the_tcp(sim_name):
    """The 10 Hz absolute TCP command, through the shared IK, reaches its target."""
    from srg.sim.robot import top_down_quat

    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE)
    try:
        env.reset(seed=0)
        target = np.array([0.5, 0.1, 0.25])
        for _ in range(20):
            obs, *_ = env.step(np.concatenate([target, top_down_quat(0.3), [0.0]]))
        assert np.linalg.norm(obs["ee_pose"][:3] - target) < 0.005
    finally:
        env.close()


def test_rendering_and_torch_training_share_a_process():
    """Mesa's llvmpipe and triton's bundled LLVM must not clash (a segfault, before the fix)."""
    import subprocess
    import sys

    code = ("import srg, torch; env = srg.make_env('pickbig', 'mujoco', image_size=(30, 40)); env.reset(seed=0); "
            "m = torch.nn.Linear(2, 2); torch.optim.AdamW(m.parameters()); print('ok')")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip().endswith("ok"), p.stderr[-2000:]


def test_an_episode_can_be_cut_to_fewer_steps_than_the_tasks_own(sim_name):
    """`max_steps` (a preset's `[eval] max_steps`) ends an episode at that step with the time limit."""
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE, max_steps=3)
    try:
        env.reset(seed=0)
        hover = np.concatenate([[0.45, 0.0, 0.3], top_down_quat(0.0), [0.0]])
        outcomes = [env.step(hover) for _ in range(3)]
        assert [o[3] for o in outcomes] == [False, False, True] and outcomes[-1][4]["end_reason"] == "time_limit"
        assert env.max_steps == 3 < env.task.max_steps
    finally:
        env.close()

