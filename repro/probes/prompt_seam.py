"""How far apart two nearly identical grasps are as policy inputs, before and after the prompt
features: the raw 6-DoF prompt (x, y, z, quaternion, width) against `grasp_prompt_features`.

    python repro/probes/prompt_seam.py

Box angles are swept in 0.1 degree steps over a full turn with the front camera's pose (the
prompt in the robot base frame, as the policy sees it); for each pair of neighbouring angles
the distance between their inputs. Writes results/checks/grasp_prompt_seam.json: the largest
neighbour distance of each representation, and the distance between +89.9 and -89.9 degrees.

It also measures what the paper's box -> 6-DoF equations, which assume a top-down camera, cost
with the front camera tilted 46.5 degrees from the vertical: for a top-down grasp on the
table at yaw psi, the box angle the camera sees, turned back into a closing axis, differs from
the true one in yaw (its horizontal direction) and leaves the horizontal plane; and the
prompt's approach axis is the optical axis, not the vertical.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch

SOURCE = Path(__file__).resolve().parents[2]


def _tilted_camera_cost(world_T_cam: np.ndarray) -> dict:
    from srg.geometry import invert_transform, transform_points
    from srg.perception.grasp import grasp_quaternion
    from srg.geometry import quat_to_matrix

    cam_T_world = invert_transform(world_T_cam)
    point = np.array([0.55, 0.0, 0.03])
    yaw_err, tilt = [], []
    for psi in np.radians(np.arange(-90.0, 90.0, 0.5)):
        d = np.array([np.cos(psi), np.sin(psi), 0.0])
        a, b = transform_points(cam_T_world, np.stack([point, point + 0.01 * d]))
        theta = np.arctan2(b[1] / b[2] - a[1] / a[2], b[0] / b[2] - a[0] / a[2])  # the box angle in the image
        closing = quat_to_matrix(grasp_quaternion(theta, world_T_cam))[:, 0]
        horizontal = np.arctan2(closing[1], closing[0])
        yaw_err.append(abs((np.degrees(horizontal - psi) + 90) % 180 - 90))
        tilt.append(np.degrees(np.arcsin(abs(closing[2]))))
    optical = world_T_cam[:3, 2]
    return {"camera_tilt_from_vertical_deg": round(float(np.degrees(np.arccos(-optical[2]))), 2),
            "closing_axis_yaw_error_deg": {"max": round(max(yaw_err), 3), "median": round(float(np.median(yaw_err)), 3)},
            "closing_axis_out_of_horizontal_deg": {"max": round(max(tilt), 3), "median": round(float(np.median(tilt)), 3)}}


def main() -> None:
    from srg.files import write_json_atomic
    from srg.perception.grasp import grasp_quaternion
    from srg.policy.encoder import grasp_prompt_features
    from srg.provenance import provenance
    from srg.sim.scene import default_cameras

    world_T_cam = default_cameras(160, 120)[0].mount_T_cam
    thetas = np.radians(np.arange(-180.0, 180.0 + 1e-9, 0.1))
    raw = torch.tensor(np.stack([np.concatenate([[0.55, 0.0, 0.03], grasp_quaternion(t, world_T_cam), [0.05]])
                                 for t in thetas]), dtype=torch.float32)
    feats = grasp_prompt_features(raw)
    step_raw = torch.linalg.norm(raw[1:] - raw[:-1], dim=1)
    step_feat = torch.linalg.norm(feats[1:] - feats[:-1], dim=1)
    i, j = int(np.argmin(np.abs(thetas - np.radians(89.9)))), int(np.argmin(np.abs(thetas - np.radians(-89.9))))
    result = {
        "command": "python repro/probes/prompt_seam.py",
        "angles_deg": [-180.0, 180.0, 0.1],
        "largest_neighbour_distance": {"raw_prompt": round(float(step_raw.max()), 5),
                                       "features": round(float(step_feat.max()), 5)},
        "median_neighbour_distance": {"raw_prompt": round(float(step_raw.median()), 5),
                                      "features": round(float(step_feat.median()), 5)},
        "plus_minus_89_9_deg": {"raw_prompt": round(float(torch.linalg.norm(raw[i] - raw[j])), 5),
                                "features": round(float(torch.linalg.norm(feats[i] - feats[j])), 5)},
        "tilted_camera": _tilted_camera_cost(world_T_cam),
        "provenance": provenance(),
    }
    write_json_atomic(SOURCE / "results" / "checks" / "grasp_prompt_seam.json", result)
    print(json.dumps({k: v for k, v in result.items() if k != "provenance"}))


if __name__ == "__main__":
    sys.exit(main())
