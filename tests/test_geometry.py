import numpy as np

from srg.geometry import (invert_transform, look_at, make_transform, matrix_to_quat, project_points,
                          quat_multiply, quat_to_matrix, rotation_error, transform_points, wrap_angle)
from srg.sim.scene import Intrinsics


def random_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_quaternion_matrix_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = random_quat(rng)
        q2 = matrix_to_quat(quat_to_matrix(q))
        assert np.isclose(abs(np.dot(q, q2)), 1.0, atol=1e-9)
        assert q2[3] >= 0


def test_quat_multiply_matches_matrix_product():
    rng = np.random.default_rng(1)
    a, b = random_quat(rng), random_quat(rng)
    assert np.allclose(quat_to_matrix(quat_multiply(a, b)), quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-9)


def test_rotation_error_is_the_rotation_between_frames():
    rng = np.random.default_rng(2)
    for _ in range(20):
        Ra, Rb = quat_to_matrix(random_quat(rng)), quat_to_matrix(random_quat(rng))
        w = rotation_error(Ra, Rb)
        angle = np.linalg.norm(w)
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / max(angle, 1e-12)
        R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
        assert np.allclose(R @ Rb, Ra, atol=1e-7)


def test_look_at_and_projection():
    T = look_at(eye=(1, 0, 1), target=(0, 0, 0))
    K = Intrinsics(100, 100, 49.5, 39.5, 100, 80)
    uv, z = project_points(K, T, [[0, 0, 0]])
    assert np.allclose(uv, [[49.5, 39.5]]) and np.isclose(z[0], np.sqrt(2))
    # a point above the target appears higher in the image (smaller v)
    uv_up, _ = project_points(K, T, [[0, 0, 0.1]])
    assert uv_up[0, 1] < 39.5


def test_transform_inverse():
    rng = np.random.default_rng(3)
    T = make_transform(rng.normal(size=3), random_quat(rng))
    p = rng.normal(size=(5, 3))
    assert np.allclose(transform_points(invert_transform(T), transform_points(T, p)), p)
    assert np.allclose(wrap_angle([np.pi + 0.1, -np.pi - 0.1]), [-np.pi + 0.1, np.pi - 0.1])
