"""The two simulators build the same world: cameras and intrinsics agree (every task's poses and
silhouettes: tests/test_task_contract.py)."""

import numpy as np

from srg.geometry import project_points
from srg.tasks import TASKS

from conftest import reset_to

TASK = TASKS.get("pickbig")


def test_known_points_land_on_the_same_pixel(pickbig_backends):
    """World points through each backend's front camera (its own intrinsics and extrinsics)
    land on the same pixel, and so do the rendered silhouettes of the blocks."""
    points = np.array([[0.5, 0.0, 0.0], [0.65, 0.15, 0.0], [0.4, -0.2, 0.1], [0.55, 0.05, 0.3]])
    uvs, centroids = {}, {}
    for sim, b in pickbig_backends.items():
        uvs[sim], _ = project_points(b.camera_intrinsics("front"), b.camera_pose("front"), points)
        centroids[sim] = []
        for seed in range(8):
            reset_to(b, TASK, seed=seed)
            seg = b.render("front", depth=False, seg=True).seg
            for o in TASK.objects:
                vv, uu = np.nonzero(seg == b.scene.seg_id(o.name))
                centroids[sim].append([uu.mean(), vv.mean()])
    (a, ua), (c, uc) = uvs.items()
    assert np.abs(ua - uc).max() < 1.0
    assert np.all((ua >= 0) & (ua < [160, 120]))
    gap = np.linalg.norm(np.array(centroids[a]) - np.array(centroids[c]), axis=1)
    assert gap.max() < 1.0, gap


def test_intrinsics_identical(pickbig_backends):
    (a, ba), (c, bc) = pickbig_backends.items()
    for cam in ("front", "wrist"):
        assert ba.camera_intrinsics(cam) == bc.camera_intrinsics(cam)
    reset_to(ba, TASK, 0)
    reset_to(bc, TASK, 0)
    assert np.allclose(ba.camera_pose("wrist"), bc.camera_pose("wrist"), atol=1e-4)
