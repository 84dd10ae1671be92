import numpy as np
import pytest
import torch

from srg.geometry import look_at, quat_angle, quat_to_matrix
from srg.perception import GRASP_DETECTORS, build_detector
from srg.perception.grasp import (GraspPromptSmoother, OracleDetector, box_corners, decode, grasp_pose_from_box,
                                  grasp_targets, wrap_half_turn)
from srg.sim.scene import Intrinsics

K = Intrinsics(fx=134.8, fy=134.8, cx=79.5, cy=59.5, width=160, height=120)


def project(p_cam):
    return np.array([K.fx * p_cam[0] / p_cam[2] + K.cx, K.fy * p_cam[1] / p_cam[2] + K.cy])


def test_six_dof_round_trip_against_an_independent_computation():
    """A known grasp in the camera frame -> pixel box -> back: within 1 mm and 0.5 degrees."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        p = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15), rng.uniform(0.6, 1.2)])
        theta = rng.uniform(-np.pi / 2, np.pi / 2)
        width = rng.uniform(0.02, 0.08)
        uv = project(p)
        depth = np.full((K.height, K.width), p[2], np.float32)  # the surface at the grasp's depth
        w_px = width * K.fx / p[2]
        g = grasp_pose_from_box([uv[0], uv[1], w_px, 3.0, theta], depth, K)
        assert np.linalg.norm(g[:3] - p) < 1e-3
        assert np.isclose(np.linalg.norm(g[3:7]), 1.0)
        # independent rotation: theta about the optical axis
        c, s = np.cos(theta), np.sin(theta)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        assert np.degrees(np.arccos(np.clip((np.trace(quat_to_matrix(g[3:7]).T @ R) - 1) / 2, -1, 1))) < 0.5
        assert abs(g[7] - width) < 1e-3


def test_theta_and_theta_plus_pi_are_the_same_grasp():
    depth = np.full((K.height, K.width), 0.9, np.float32)
    a = grasp_pose_from_box([70, 50, 8, 3, 0.4], depth, K)
    b = grasp_pose_from_box([70, 50, 8, 3, 0.4 + np.pi], depth, K)
    assert np.allclose(a, b)


def test_base_frame_conversion_and_robust_depth():
    T = look_at((1.0, 0.0, 0.6), (0.5, 0.0, 0.0))
    depth = np.full((K.height, K.width), 0.8, np.float32)
    depth[60, 80] = 5.0  # one bad pixel at the centre does not move the median
    cam = grasp_pose_from_box([80, 60, 8, 3, 0.0], depth, K)
    world = grasp_pose_from_box([80, 60, 8, 3, 0.0], depth, K, world_T_cam=T)
    assert np.isclose(cam[2], 0.8)
    assert np.allclose(world[:3], T[:3, :3] @ cam[:3] + T[:3, 3])
    assert quat_angle(world[3:7], cam[3:7]) > 0.1  # rotated into the base frame


def test_kalman_smoother_reduces_jitter_and_handles_the_wrap():
    rng = np.random.default_rng(1)
    n = 80
    t = np.arange(n) * 0.1
    truth = np.stack([0.5 + 0.05 * t, 0.1 * np.sin(t), 0.1 + 0 * t, wrap_half_turn(1.2 + 0.25 * t), 0.05 + 0 * t], 1)
    noisy = truth + rng.normal(0, [0.006, 0.006, 0.006, 0.1, 0.004], truth.shape)
    noisy[:, 3] = wrap_half_turn(noisy[:, 3])  # the measured angle jumps between +-pi/2
    sm = GraspPromptSmoother()
    out = np.array([sm.update(m) for m in noisy])
    # jitter: frame-to-frame change of the error; the filter must calm it without lagging
    jitter = lambda est: np.linalg.norm(np.diff(est[20:, :3] - truth[20:, :3], axis=0), axis=1).mean()
    err = lambda est: np.linalg.norm(est[20:, :3] - truth[20:, :3], axis=1).mean()
    assert jitter(out) < 0.6 * jitter(noisy) and err(out) < 0.9 * err(noisy)
    ang = lambda est: np.abs(wrap_half_turn(est[20:, 3] - truth[20:, 3]))
    assert ang(out).mean() < 0.8 * ang(noisy).mean()
    assert ang(out).max() < np.radians(30)  # never swings through a half turn at the wrap
    sm.reset()
    assert sm.update(None) is None and not sm.initialised


def test_oracle_detector_noise_and_dropout():
    labels = np.array([[[50, 40, 8, 3, 0.2, 0], [90, 40, 6, 2, -0.3, 1]]] * 200, float)
    det = OracleDetector().detect(None, None, (1,), labels=labels)
    assert np.allclose(det.boxes[:, :2], [90, 40]) and np.all(det.classes == 1) and det.detected.all()
    noisy = OracleDetector(noise_px=2.0, dropout=0.25, seed=0).detect(None, None, (0,), labels=labels)
    assert 0.6 < noisy.detected.mean() < 0.9
    spread = np.nanstd(noisy.boxes[:, 0])
    assert spread > 1.0 and spread < 3.0
    with pytest.raises(ValueError):
        OracleDetector().detect(None, None, (0,))
    # asked for any of several classes (any cup), the one on the table is returned: an object
    # parked off the table has no box
    parked = labels[:1].copy()
    parked[0, 0, :5] = np.nan
    det = OracleDetector().detect(None, None, (0, 1), labels=parked)
    assert det.classes[0] == 1 and np.allclose(det.boxes[0, :2], [90, 40])


def test_centre_targets_decode_back_to_the_boxes():
    """The learned detector's target encoding and its decoding agree to a fraction of a pixel."""
    boxes = np.array([[[41.3, 27.8, 7.0, 3.5, 0.6], [101.6, 70.2, 5.0, 2.5, -1.2]]])
    heat, reg, mask = grasp_targets(boxes, np.array([0, 1]), np.ones((1, 2)), 2, 30, 40)
    logits = torch.logit(heat.clamp(1e-4, 1 - 1e-4))
    for c in (0, 1):
        d = decode(logits, reg, (c,))
        assert np.allclose(d.boxes[0, :4], boxes[0, c, :4], atol=1e-3) and d.classes[0] == c
        assert abs(wrap_half_turn(d.boxes[0, 4] - boxes[0, c, 4])) < 1e-3
    # asked for either class, the best box of the two is returned, with its class
    logits[0, 0] -= 1.0
    both = decode(logits, reg, (1, 0))
    assert both.classes[0] == 1 and np.allclose(both.boxes[0, :2], boxes[0, 1, :2], atol=1e-3)


def test_yolo_obb_is_optional_with_an_install_hint(tmp_path):
    assert "yolo_obb" in GRASP_DETECTORS.names()
    try:
        import ultralytics  # noqa: F401  (only whether it is there)
    except ImportError:
        with pytest.raises(ImportError, match="pip install ultralytics"):
            build_detector("yolo_obb", tmp_path)
    else:
        with pytest.raises(FileNotFoundError, match="weights"):
            build_detector("yolo_obb", tmp_path)


def test_yolo_obb_label_export(tmp_path):
    from types import SimpleNamespace

    from srg.perception.grasp import export_yolo_obb

    class Frames(SimpleNamespace):
        def __len__(self):
            return len(self.rgb)

    frames = Frames(rgb=np.zeros((1, 120, 160, 3), np.uint8), camera=np.array([0]),
                             boxes=np.array([[[80, 60, 20, 10, 0.0]]]), visible=np.array([[1.0]]),
                             classes=np.array([[0]]), episode=np.array([3]), step=np.array([7]))
    assert export_yolo_obb(frames, tmp_path) == 1
    line = (tmp_path / "labels" / "e00003_s0007.txt").read_text().split()
    corners = np.array(line[1:], float).reshape(4, 2) * [160, 120]
    assert line[0] == "0" and np.allclose(np.sort(corners[:, 0]), [70, 70, 90, 90])
    assert np.allclose(box_corners([80, 60, 20, 10, 0.0]), corners)


FRONT = look_at(eye=(1.08, 0.0, 0.60), target=(0.50, 0.0, 0.05))  # the front camera's pose, tilted 46.5 deg


def _prompt(theta, world_T_cam=FRONT, fold=True):
    """A grasp prompt in the base frame at box angle theta (unfolded when fold is False)."""
    from srg.geometry import matrix_to_quat
    from srg.perception.grasp import grasp_quaternion

    if fold:
        q = grasp_quaternion(theta, world_T_cam)
    else:
        ax = np.array([np.cos(theta), np.sin(theta), 0.0])
        az = np.array([0.0, 0.0, 1.0])
        q = matrix_to_quat(world_T_cam[:3, :3] @ np.stack([ax, np.cross(az, ax), az], 1))
    return torch.tensor(np.concatenate([[0.5, 0.1, 0.03], q, [0.05]]), dtype=torch.float32)


def test_the_prompt_features_do_not_see_the_grippers_half_turn():
    from srg.policy.encoder import grasp_prompt_features

    for theta in np.linspace(-np.pi, np.pi, 37):
        a = grasp_prompt_features(_prompt(theta, fold=False))
        b = grasp_prompt_features(_prompt(theta + np.pi, fold=False))
        assert torch.allclose(a, b, atol=1e-5), theta


def test_the_prompt_has_no_seam_where_the_box_angle_folds():
    """89.9 and -89.9 degrees are grasps 0.2 degrees apart: their quaternions are nearly
    opposite rotations, their features nearly the same."""
    from srg.policy.encoder import grasp_prompt_features

    a, b = _prompt(np.radians(89.9)), _prompt(np.radians(-89.9))
    assert torch.linalg.norm(a - b) > 1.0  # the raw 6-DoF prompt jumps
    assert torch.linalg.norm(grasp_prompt_features(a) - grasp_prompt_features(b)) < 0.01


def test_the_prompt_features_read_the_rotation_and_keep_a_null_prompt_null():
    from srg.policy.encoder import PROMPT_FEATURES, grasp_prompt_features

    p = _prompt(0.3)
    f = grasp_prompt_features(p)
    R = quat_to_matrix(p[3:7].numpy())
    c = R[:, 0]
    assert f.shape == (PROMPT_FEATURES,)
    assert np.allclose(f[3:6].numpy(), R[:, 2], atol=1e-5)
    assert np.allclose(f[6:9].numpy(), c * c, atol=1e-5) and np.isclose(f[-1], 0.05)
    assert torch.count_nonzero(grasp_prompt_features(torch.zeros(2, 8))) == 0
