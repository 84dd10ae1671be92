"""Contract of every registered simulator backend (parametrized over SIMULATORS.names())."""

import numpy as np
import pytest

from srg.geometry import invert_transform, make_transform, project_points, quat_to_matrix, transform_points
from srg.sim.base import SimBackend
from srg.sim.robot import HAND_LINK, HOME_Q, MAX_FINGER_WIDTH, panda_kinematics
from srg.sim.scene import SEG_BACKGROUND, SEG_ROBOT
from srg.tasks import TASKS

from conftest import reset_to

TASK = TASKS.get("pickbig")


def box_corners(size, pos, quat):
    half = np.asarray(size) / 2
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return transform_points(make_transform(pos, quat), signs * half)


def test_backend_implements_protocol(pickbig_backends, sim_name):
    assert isinstance(pickbig_backends[sim_name], SimBackend)


def test_render_shapes_and_types(pickbig_backends, sim_name):
    b = pickbig_backends[sim_name]
    reset_to(b, TASK, seed=0)
    for cam in ("front", "wrist"):
        f = b.render(cam, depth=True, seg=True)
        assert f.rgb.shape == (120, 160, 3) and f.rgb.dtype == np.uint8
        assert f.depth.shape == (120, 160) and f.depth.dtype == np.float32
        assert f.seg.shape == (120, 160) and np.issubdtype(f.seg.dtype, np.integer)
        assert np.all(f.depth > 0) and np.isfinite(f.depth).all()
        ids = set(np.unique(f.seg))
        assert SEG_BACKGROUND in ids and SEG_ROBOT in ids
        assert {TASK.scene(160, 120).seg_id(o.name) for o in TASK.objects} <= ids


def test_shared_kinematics_match_the_engine(pickbig_backends, sim_name):
    """The controller's URDF kinematics and the engine agree on the hand pose."""
    b = pickbig_backends[sim_name]
    kin = panda_kinematics()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = HOME_Q + rng.uniform(-0.4, 0.4, 7)
        b.reset(q, MAX_FINGER_WIDTH, TASK.initial_state(0).object_poses)
        hand = kin.tcp_pose(q) @ invert_transform(kin.hand_T_tcp)
        pos, quat = b.body_pose(HAND_LINK)
        assert np.allclose(pos, hand[:3, 3], atol=1e-5)
        assert np.allclose(quat_to_matrix(quat), hand[:3, :3], atol=1e-5)
        assert np.allclose(b.joint_positions()[:7], q, atol=1e-6)


def test_renders_agree_with_exposed_intrinsics_and_extrinsics(pickbig_backends, sim_name):
    """Each block's silhouette in the segmentation spans its projected box corners.

    A silhouette's extreme pixel centres lie half a pixel inside the projected extremes on
    average (pixel-centre sampling), so the edge offsets average to +-0.5 px; a half-pixel
    shift of the renderer against the intrinsics would move that average by 0.5. Single edges
    may miss by up to 1.5 px where a sharp corner covers no pixel centre. The depth at a top
    face's centre is that face's depth along the optical axis."""
    b = pickbig_backends[sim_name]
    offsets = []
    for seed in range(8):
        reset_to(b, TASK, seed=seed)
        K, T = b.camera_intrinsics("front"), b.camera_pose("front")
        f = b.render("front", depth=True, seg=True)
        for o in TASK.objects:
            pos, quat = b.body_pose(o.name)
            uv, _ = project_points(K, T, box_corners(o.size, pos, quat))
            vv, uu = np.nonzero(f.seg == b.scene.seg_id(o.name))
            assert len(uu) > 10
            offsets.append([uu.min() - uv[:, 0].min(), uu.max() - uv[:, 0].max(),
                            vv.min() - uv[:, 1].min(), vv.max() - uv[:, 1].max()])
            top = pos + quat_to_matrix(quat) @ np.array([0, 0, o.size[2] / 2])
            uvt, zt = project_points(K, T, top[None])
            assert abs(f.depth[int(round(uvt[0, 1])), int(round(uvt[0, 0]))] - zt[0]) < 0.005
    offsets = np.array(offsets)
    assert np.abs(offsets).max() <= 1.5
    assert np.allclose(offsets.mean(axis=0), [0.5, -0.5, 0.5, -0.5], atol=0.2)


def test_wrist_camera_follows_the_hand(pickbig_backends, sim_name):
    b = pickbig_backends[sim_name]
    reset_to(b, TASK, seed=0)
    cam = b.scene.camera("wrist")
    expected = make_transform(*b.body_pose(HAND_LINK)) @ cam.mount_T_cam
    assert np.allclose(b.camera_pose("wrist"), expected, atol=1e-5)


def test_contacts_and_physics_parameters(pickbig_backends, sim_name):
    b = pickbig_backends[sim_name]
    reset_to(b, TASK, seed=0)
    assert not b.in_contact("panda_leftfinger", "big_block")
    assert b.is_finite()
    params = b.physics_parameters()
    assert params["engine"] == sim_name and params["timestep"] == pytest.approx(0.002)
    assert set(params["objects"]) == {o.name for o in TASK.objects}


def test_objects_rest_where_placed(pickbig_backends, sim_name):
    b = pickbig_backends[sim_name]
    state = reset_to(b, TASK, seed=5, settle=200)
    for name, (pos, quat) in state.object_poses.items():
        p, q = b.body_pose(name)
        assert np.linalg.norm(p - pos) < 1e-3
        assert abs(abs(np.dot(q, quat)) - 1) < 1e-4
