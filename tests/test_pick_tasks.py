"""PickCup and PickGoods as the paper describes them: which scene a seed shows (few-shot cups in
exactly 5 and 10 of the first 100 demonstrations), what the prompt asks for, and which grasps
count as each object's strategy."""

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import SMALL_IMAGE, run_expert

import srg
from srg.geometry import make_transform, yaw_quat
from srg.sim.robot import top_down_quat
from srg.tasks import TASKS
from srg.tasks.task import DEMO_SEED_LIMIT

CUP, GOODS = TASKS.get("pickcup"), TASKS.get("pickgoods")


def test_demo_seeds_below_the_evaluation_splits():
    from srg.context import SPLIT_SEED_BASE

    assert min(SPLIT_SEED_BASE.values()) >= DEMO_SEED_LIMIT


def test_few_shot_cups_appear_in_exactly_5_and_10_of_the_first_100_demos_at_every_position():
    states = [CUP.initial_state(s) for s in range(100)]
    counts = {c: sum(s.target == c for s in states) for c in CUP.cups}
    assert counts["green_mug"] == 5 and counts["plastic_cup"] == 10 and set(CUP.few_shot) == {"green_mug", "plastic_cup"}
    assert sorted(counts[c] for c in CUP.cups if c not in CUP.few_shot) == [28, 28, 29]  # 85 in turn
    for cup in CUP.cups:
        assert {s.placement for s in states if s.target == cup} == {p.name for p in CUP.placements}
    assert not any(CUP.initial_state(s).target in CUP.few_shot for s in range(100, 400))  # a larger demo set
    assert all(len(s.present) == 1 for s in states)


def test_twenty_trials_try_every_cup_at_every_position_once():
    for base in (1_000_000, 2_000_000):
        cells = [(CUP.initial_state(base + i).target, CUP.initial_state(base + i).placement) for i in range(20)]
        assert len(set(cells)) == 20 and {c for c, _ in cells} == set(CUP.cups)


def test_pickgoods_asks_for_each_item_in_turn_among_all_six_objects():
    states = [GOODS.initial_state(1_000_000 + i) for i in range(24)]
    assert [s.target for s in states[:4]] == list(GOODS.items)
    assert len({s.placement for s in states}) == len(GOODS.placements)
    for s in states:
        assert set(s.present) == {o.name for o in GOODS.objects}
        prompt = GOODS.prompt_for(s)
        assert GOODS.prompted_objects(prompt) == (s.target,)
        assert GOODS.prompted_classes(prompt) == (GOODS.class_id(s.target),)
    with pytest.raises(ValueError, match="names none of the items"):
        GOODS.prompted_objects("pick up the soda can")  # a distractor is never asked for
    assert set(CUP.prompted_classes(CUP.prompt)) == {CUP.class_id(c) for c in CUP.cups}


class _Poses:
    """A backend that only answers body_pose, for the grasp-strategy rule."""

    def __init__(self, poses):
        self.poses = poses

    def body_pose(self, name):
        return self.poses[name]


def _tcp(pos, closing_yaw):
    return make_transform(np.asarray(pos, float), top_down_quat(closing_yaw))


def test_the_strategy_of_a_round_cup_is_judged_at_the_turn_that_fits():
    """A round cup's wall held anywhere round its rim, radially, is the wall strategy; held
    tangentially, or in the middle, it is not. A tumbler is held across its diameter along any
    axis, but not off its axis."""
    centre = np.array([0.55, 0.0, CUP.object("paper_cup").rest_height])
    backend = _Poses({"paper_cup": (centre, yaw_quat(0.3)), "tumbler": (centre, yaw_quat(-1.0))})
    wall = CUP.grasps["paper_cup"]
    radius, z = np.hypot(*wall.position[:2]), centre[2] + wall.position[2]
    for angle in (0.0, 1.2, 2.5, -2.0):
        at = centre + [radius * np.cos(angle), radius * np.sin(angle), 0.0]
        at[2] = z
        assert CUP.grasp_matches(backend, _tcp(at, angle), "paper_cup")  # radial: one finger inside
        assert not CUP.grasp_matches(backend, _tcp(at, angle + np.pi / 2), "paper_cup")  # along the wall
    assert not CUP.grasp_matches(backend, _tcp([*centre[:2], z], 0.0), "paper_cup")
    for yaw in (0.0, 0.7, -1.4):
        assert CUP.grasp_matches(backend, _tcp(centre, yaw), "tumbler")
    assert not CUP.grasp_matches(backend, _tcp(centre + [0.03, 0.0, 0.0], 0.0), "tumbler")


def test_the_bottle_is_held_by_its_neck_not_its_body():
    bottle = GOODS.object("bottle")
    centre = np.array([0.55, 0.0, bottle.rest_height])
    backend = _Poses({"bottle": (centre, yaw_quat(0.4))})
    neck = centre + GOODS.grasps["bottle"].position
    assert GOODS.grasp_matches(backend, _tcp(neck, 1.0), "bottle")
    assert not GOODS.grasp_matches(backend, _tcp(neck - [0.0, 0.0, 0.05], 1.0), "bottle")


def _monitor(height, tilt_deg, held=True):
    return SimpleNamespace(target="mug", present=("mug",), height_above_rest=lambda name: height,
                           tilt=lambda name: np.radians(tilt_deg), held=lambda name: held)


def test_a_cup_counts_as_picked_only_lifted_upright_and_held():
    assert CUP.success_condition(_monitor(0.12, 10))
    assert not CUP.success_condition(_monitor(0.12, 35))  # tipped over in the hand
    assert not CUP.success_condition(_monitor(0.08, 0))
    assert not CUP.success_condition(_monitor(0.12, 0, held=False))


def test_a_mug_lifted_by_its_body_is_no_handle_grasp(sim_name):
    """The expert closes across the mug's body instead of its handle: the mug may come up, but
    the grasp is not the mug's strategy."""
    seed = next(s for s in range(1_000_000, 1_000_020) if CUP.initial_state(s).target == "mug")
    handle_x = CUP.grasps["mug"].position[0]
    env = srg.make_env("pickcup", sim_name, image_size=SMALL_IMAGE)
    try:
        info = run_expert(env, seed, grasp_shift=(-handle_x, 0.0))
        assert info["grasp_attempts"] >= 1 and info["grasp_successes"] == 0
    finally:
        env.close()
