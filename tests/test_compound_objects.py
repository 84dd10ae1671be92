"""Objects made of several primitives (what cups with handles need) behave alike in both
engines: they come to rest where the scene says, upright, render into their own segmentation id
with every part, and the two simulators agree on where they settle."""

import numpy as np
import pytest

from srg.geometry import quat_to_matrix, yaw_quat
from srg.sim import SIMULATORS, make_backend
from srg.sim.robot import HOME_Q, MAX_FINGER_WIDTH
from srg.sim.scene import CompoundObject, Part, SceneSpec, default_cameras

MUG = CompoundObject(
    "mug", parts=(Part("cylinder", (0.035, 0.09), pos=(0.0, 0.0, 0.0)),
                  Part("box", (0.03, 0.012, 0.06), pos=(0.047, 0.0, 0.0), rgba=(0.9, 0.9, 0.9, 1.0))),
    mass=0.15, friction=1.0, rgba=(0.2, 0.5, 0.8, 1.0))
PLACED = np.array([0.55, 0.05, MUG.rest_height])
YAW = 0.6


def test_compound_geometry():
    assert MUG.rest_height == pytest.approx(0.045)
    assert MUG.size == pytest.approx((0.035 + 0.047 + 0.015, 0.07, 0.09))
    masses = MUG.part_masses()
    assert sum(masses) == pytest.approx(MUG.mass) and masses[0] > masses[1]
    with pytest.raises(ValueError, match="radius, height"):
        Part("cylinder", (0.03, 0.05, 0.1))
    with pytest.raises(ValueError, match="shape must be"):
        Part("sphere", (0.03,))


def settle(sim: str):
    backend = make_backend(sim, SceneSpec(objects=(MUG,), cameras=default_cameras(160, 120)))
    backend.reset(HOME_Q, MAX_FINGER_WIDTH, {"mug": (PLACED, yaw_quat(YAW))})
    backend.set_joint_targets(HOME_Q, MAX_FINGER_WIDTH)
    backend.step(400)
    return backend


@pytest.fixture(scope="module")
def settled():
    backends = {s: settle(s) for s in SIMULATORS.names()}
    yield backends
    for b in backends.values():
        b.close()


@pytest.mark.parametrize("sim", SIMULATORS.names())
def test_a_compound_rests_where_it_was_placed_and_upright(settled, sim):
    pos, quat = settled[sim].body_pose("mug")
    assert np.linalg.norm(pos - PLACED) < 0.004
    up = quat_to_matrix(quat)[:, 2]
    assert np.degrees(np.arccos(np.clip(up[2], -1, 1))) < 2.0
    yaw = np.arctan2(quat_to_matrix(quat)[1, 0], quat_to_matrix(quat)[0, 0])
    assert abs(yaw - YAW) < np.radians(2)


@pytest.mark.parametrize("sim", SIMULATORS.names())
def test_every_part_renders_into_the_objects_segmentation(settled, sim):
    from srg.geometry import project_points

    b = settled[sim]
    frame = b.render("front", depth=True, seg=True)
    seg_id = SceneSpec(objects=(MUG,), cameras=()).seg_id("mug")
    pos, quat = b.body_pose("mug")
    R = quat_to_matrix(quat)
    for part in MUG.parts:  # the pixel at each part's centre shows the mug
        uv, _ = project_points(b.camera_intrinsics("front"), b.camera_pose("front"), (pos + R @ np.array(part.pos))[None])
        u, v = np.round(uv[0]).astype(int)
        assert frame.seg[v, u] == seg_id, f"{sim}: part {part.shape} not in the mug's segmentation"


def test_both_simulators_settle_it_alike(settled):
    poses = [settled[s].body_pose("mug")[0] for s in SIMULATORS.names()]
    assert max(np.linalg.norm(p - poses[0]) for p in poses) < 0.004
