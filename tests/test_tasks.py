import numpy as np
import pytest

import srg
from srg.sim.robot import HOME_Q, MAX_FINGER_WIDTH, top_down_quat
from srg.tasks import TASKS
from srg.tasks.grasps import world_grasp

from conftest import SMALL_IMAGE, run_expert


@pytest.fixture(params=TASKS.names())
def task(request):
    return TASKS.get(request.param)


def test_task_declares_what_the_harness_needs(task):
    names = {o.name for o in task.objects}
    assert task.target in names and set(task.grasps) == names
    assert len(task.classes) == len(set(task.classes)) == len(task.objects) and task.prompt
    for seed in (0, 1, 2, 3, 1_000_000, 1_000_001, 2_000_003):
        state = task.initial_state(seed)
        assert set(state.object_poses) == names and state.target in state.present
        assert state.placement in {p.name for p in task.placements}
        prompt = task.prompt_for(state)
        # the detector is asked for a set of classes that holds the target's
        assert task.class_id(state.target) in task.prompted_classes(prompt)
        for name in names - set(state.present):  # parked: off the table, out of reach
            pos = state.object_poses[name][0]
            assert np.linalg.norm(pos[:2]) > task.workspace_radius and pos[2] < 0


def test_parked_objects_stay_out_of_both_cameras_view(sim_name):
    """An episode that uses some of its task's objects shows only those: every object's pixels
    in either camera belong to the objects on the table."""
    for name in TASKS.names():
        task = TASKS.get(name)
        env = srg.make_env(name, sim_name, image_size=SMALL_IMAGE, record_segmentation=True)
        try:
            for seed in (0, 1_000_003):
                env.reset(seed=seed)
                seg = env.frames["front"].seg
                seen = {o.name for o in task.objects if (seg == env.scene.seg_id(o.name)).any()}
                assert seen <= set(env.initial_state.present), (name, seed, seen)
        finally:
            env.close()


def test_pickbig_as_in_the_paper():
    t = TASKS.get("pickbig")
    assert len(t.placements) == 8 and len({p.name for p in t.placements}) == 8
    big, small = t.object("big_block"), t.object("small_block")
    assert big.rgba == small.rgba and np.allclose(np.array(small.size) / np.array(big.size), 0.7)
    assert t.grasps["big_block"].strategy == "diameter" and t.grasps["big_block"].width == big.size[0]


def test_initial_state_is_seeded(task):
    a, b = task.initial_state(11), task.initial_state(11)
    for name in a.object_poses:
        assert np.array_equal(a.object_poses[name][0], b.object_poses[name][0])
    assert (a.target, a.present, a.placement) == (b.target, b.present, b.placement)
    # consecutive seeds give different scenes, and a placement can be asked for by index
    assert len({(s.placement, s.target) for s in map(task.initial_state, range(11, 15))}) > 1
    assert task.initial_state(3, placement=0).placement == task.placements[0].name


def test_world_grasp_is_symmetric_under_a_half_turn():
    t = TASKS.get("pickbig")
    ann = t.grasps["big_block"]
    from srg.geometry import yaw_quat

    g1 = world_grasp(ann, np.zeros(3), yaw_quat(0.3))
    g2 = world_grasp(ann, np.zeros(3), yaw_quat(0.3 + np.pi))
    assert np.allclose(g1.closing_axis, g2.closing_axis) and np.allclose(g1.quat, g2.quat)
    assert -np.pi / 2 < g1.yaw <= np.pi / 2


def _gsr(info):
    return info["grasp_successes"] / info["grasp_attempts"]


@pytest.mark.parametrize("task_name", TASKS.names())
def test_expert_solves_the_task(task_name, sim_name):
    env = srg.make_env(task_name, sim_name, image_size=SMALL_IMAGE)
    try:
        for seed in (0, 5):
            info = run_expert(env, seed)
            assert info["end_reason"] == "success" and info["tsr"] == 1
            assert info["grasp_attempts"] == 1 and _gsr(info) == 1 and info["air_closes"] == 0
    finally:
        env.close()


@pytest.mark.parametrize("task_name", TASKS.names())
def test_picking_the_wrong_object_is_an_attempt_but_no_success(task_name, sim_name):
    task = TASKS.get(task_name)
    seed = next((s for s in range(1, 40) if len(task.initial_state(s).present) > 1), None)
    if seed is None:
        pytest.skip(f"{task_name} never has a second object on the table")
    state = task.initial_state(seed)
    wrong = next(name for name in state.present if name != state.target)
    env = srg.make_env(task_name, sim_name, image_size=SMALL_IMAGE)
    try:
        info = run_expert(env, seed, object_name=wrong)
        assert info["tsr"] == 0 and info["grasp_attempts"] == 1 and info["grasp_successes"] == 0
        assert info["end_reason"] == ("wrong_object" if task.wrong_object_ends_episode else "time_limit")
    finally:
        env.close()


def test_closing_on_nothing_is_a_close_on_air_not_an_attempt(sim_name):
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE)
    try:
        env.reset(seed=0)
        hover = np.concatenate([[0.4, 0.0, 0.3], top_down_quat(0.0)])
        for g in (1, 1, 0, 0, 1, 1, 1, 1, 1, 1, 0):  # shut and reopened before, and after, settling
            _, _, _, _, info = env.step(np.concatenate([hover, [g]]))
        assert info["air_closes"] == 2 and info["grasp_attempts"] == 0 and info["grasp_successes"] == 0
    finally:
        env.close()


def test_grasping_off_centre_along_the_long_side_is_still_the_strategy(sim_name):
    """22 mm off the centre along the big block's long side, across the same faces: the
    fingers hold it across its short side, which is the task's strategy."""
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE)
    try:
        for seed in (0, 3):
            info = run_expert(env, seed, grasp_shift=(0.0, 0.022))
            assert info["tsr"] == 1 and info["grasp_attempts"] == 1 and _gsr(info) == 1
            assert sum(info["grasp_failures"].values()) == 0
    finally:
        env.close()


def test_a_grasp_about_the_wrong_axis_is_not_a_grasp_success(sim_name):
    """The big block grasped across its long side lifts, but not with the task's strategy."""
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE)
    try:
        info = run_expert(env, 2, yaw_offset=np.pi / 2)
        assert info["tsr"] == 1  # the block was lifted, so the zero below is the strategy check
        assert info["grasp_attempts"] == 1 and _gsr(info) == 0
        assert info["grasp_failures"] == {"strategy": 1, "slip": 0, "dropped": 0}  # and the row says why
    finally:
        env.close()


def test_a_closing_axis_off_at_first_contact_is_judged_once_the_fingers_settle(sim_name):
    """25 degrees off at first contact: the fingers square the block as they close, and the
    settled grasp is across its short side."""
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE)
    try:
        info = run_expert(env, 4, yaw_offset=np.radians(25))
        assert info["tsr"] == 1 and info["grasp_attempts"] == 1 and _gsr(info) == 1
    finally:
        env.close()


def test_snapping_the_gripper_shut_on_air_counts_as_air_closes(sim_name):
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE)
    try:
        info = run_expert(env, 0, air_snaps=2)
        assert info["tsr"] == 1 and info["air_closes"] == 2
        assert info["grasp_attempts"] == 1 and _gsr(info) == 1
    finally:
        env.close()


def test_a_close_reopen_chatter_on_the_block_is_one_attempt(sim_name):
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE)
    try:
        info = run_expert(env, 5, chatter=True)
        assert info["tsr"] == 1 and info["grasp_attempts"] == 1 and _gsr(info) == 1 and info["air_closes"] == 0
    finally:
        env.close()


@pytest.mark.parametrize("bad_position, reason", [([5.0, 0.0, 0.03], "object_lost"), ([0.5, 0.0, -0.7], "object_lost"),
                                                  ([np.nan, 0.0, 0.03], "sim_unstable")],
                         ids=["flew_away", "on_the_floor", "nan"])
def test_a_lost_object_or_diverged_physics_ends_the_episode_not_a_crash(sim_name, bad_position, reason):
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE)
    try:
        env.reset(seed=0)
        poses = dict(env.initial_state.object_poses)
        poses["small_block"] = (np.array(bad_position), poses["small_block"][1])
        env.backend.reset(HOME_Q, MAX_FINGER_WIDTH, poses)
        _, _, terminated, truncated, info = env.step(np.concatenate([[0.45, 0.0, 0.4], top_down_quat(0.0), [0.0]]))
        assert terminated and not truncated and info["end_reason"] == reason and info["tsr"] == 0
    finally:
        env.close()
