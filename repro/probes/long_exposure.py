"""What a long exposure does to the images: clipped pixels by surface, and how far the image
moves during the window, against what the shutter renders.

    python repro/probes/long_exposure.py [--episodes 2] [--every 3] [--out results/checks/long_exposure]

For every simulator and task, the scripted expert plays `--episodes` validation-seed episodes
(the seeds no table uses); at every `--every`-th control step each camera's nominal render is
taken with its segmentation and depth, and split into three surfaces: the table (background
pixels whose back-projected point lies on the table top, z within 1 cm of 0), the task's
objects, and the robot. Then, per exposure of Table 1:

- the share of each surface's pixels that the sensor model (`srg.camera.expose`, noise
  included) clips at the top code in any channel, and each surface's median linear value, the
  fraction of the full well it fills at 100 ms (a surface of linear value L clips from
  100 / L ms on: the physical reading of where the nominal exposure puts it);
- the image-plane travel of the TCP and of the target object during the window: their
  projections at this observation and the next (the camera moves with the hand for the wrist
  camera), times exposure / 100 ms (blur length = image speed x exposure); and the copies the
  shutter would render for it (`srg.shutter`: a sub-frame every GAP_PX of motion, at most
  MAX_SUBFRAMES), with the gap between copies that leaves (travel / (copies - 1)).

Writes summary.json (per simulator, camera and exposure) into `--out`.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from srg.camera import _LINEAR_OF_CODE, expose
from srg.context import trial_seed
from srg.env import make_env
from srg.exposures import EXPOSURES_MS
from srg.geometry import project_points, transform_points
from srg.layout import SOURCE_ROOT
from srg.provenance import provenance
from srg.shutter import GAP_PX, MAX_SUBFRAMES
from srg.sim import SIMULATORS
from srg.sim.scene import FIRST_OBJECT_SEG_ID, SEG_ROBOT
from srg.tasks import TASKS

SURFACES = ("table", "objects", "robot")
TABLE_TOLERANCE_M = 0.01
STILL_PX = 0.5  # less image travel than this in a window renders as one sharp frame


def surfaces(backend, camera: str, frame) -> dict[str, np.ndarray]:
    """Boolean masks of the table, the objects and the robot in one render."""
    K, world_T_cam = backend.camera_intrinsics(camera), backend.camera_pose(camera)
    h, w = frame.depth.shape
    vv, uu = np.mgrid[0:h, 0:w]
    z = frame.depth
    cam = np.stack([(uu - K.cx) / K.fx * z, (vv - K.cy) / K.fy * z, z], -1).reshape(-1, 3)
    world_z = transform_points(world_T_cam, cam)[:, 2].reshape(h, w)
    background = frame.seg < SEG_ROBOT
    return {"table": background & (np.abs(world_z) < TABLE_TOLERANCE_M),
            "objects": frame.seg >= FIRST_OBJECT_SEG_ID, "robot": frame.seg == SEG_ROBOT}


def tracked_pixels(env, camera: str) -> np.ndarray:
    """Where the TCP and the target object are in the camera's image now ((2, 2))."""
    b = env.backend
    points = np.array([env.tcp_pose()[0], b.body_pose(env.initial_state.target)[0]])
    uv, _ = project_points(b.camera_intrinsics(camera), b.camera_pose(camera), points)
    return uv


def copies(travel_px: float) -> int:
    return min(MAX_SUBFRAMES, 1 + math.ceil(travel_px / GAP_PX)) if travel_px >= STILL_PX else 1


def measure(sim: str, task: str, episodes: int, every: int) -> dict:
    env = make_env(task, sim, record_segmentation=True)
    rng = np.random.default_rng(0)
    clipped = {c: {e: {s: [0, 0] for s in SURFACES} for e in EXPOSURES_MS} for c in ("front", "wrist")}
    linear = {c: {s: [] for s in SURFACES} for c in ("front", "wrist")}
    speed = {c: {"tcp": [], "target": []} for c in ("front", "wrist")}  # px per 100 ms (one control period)
    try:
        for episode in range(episodes):
            env.reset(seed=trial_seed(episode, "val"))
            expert = env.task.expert(np.random.default_rng(trial_seed(episode, "val")))
            expert.reset(env.backend, env.initial_state.target)
            step, done = 0, False
            while not done:
                sample = step % every == 0
                if sample:
                    before = {c: tracked_pixels(env, c) for c in ("front", "wrist")}
                    for c in ("front", "wrist"):
                        frame = env.backend.render(c, depth=True, seg=True)
                        masks = surfaces(env.backend, c, frame)
                        lin = _LINEAR_OF_CODE[frame.rgb].max(-1)
                        for s, m in masks.items():
                            if m.any():
                                linear[c][s].append(float(np.median(lin[m])))
                        for e in EXPOSURES_MS:
                            top = (expose(frame.rgb, e, rng) == 255).any(-1)
                            for s, m in masks.items():
                                clipped[c][e][s][0] += int((top & m).sum())
                                clipped[c][e][s][1] += int(m.sum())
                _, _, terminated, truncated, _ = env.step(expert.act(env.backend))
                done = terminated or truncated
                if sample and not done:
                    for c in ("front", "wrist"):
                        moved = np.linalg.norm(tracked_pixels(env, c) - before[c], axis=1)
                        speed[c]["tcp"].append(float(moved[0]))
                        speed[c]["target"].append(float(moved[1]))
                step += 1
    finally:
        env.close()
    return {"clipped": clipped, "linear": linear, "speed": speed}


def summarise(parts: list[dict]) -> dict:
    out = {}
    for c in ("front", "wrist"):
        lin = {s: [v for p in parts for v in p["linear"][c][s]] for s in SURFACES}
        spd = {k: np.array([v for p in parts for v in p["speed"][c][k]]) for k in ("tcp", "target")}
        cam = {"median_linear_value": {s: round(float(np.median(v)), 3) if v else None for s, v in lin.items()},
               "clips_from_ms": {s: round(100 / float(np.median(v)), 1) if v else None for s, v in lin.items()},
               "per_exposure": {}}
        for e in EXPOSURES_MS:
            k = {s: sum(p["clipped"][c][e][s][0] for p in parts) for s in SURFACES}
            n = {s: sum(p["clipped"][c][e][s][1] for p in parts) for s in SURFACES}
            travel = {w: spd[w] * e / 100 for w in spd}
            cam["per_exposure"][f"{e:g}"] = {
                "clipped_share": {s: round(k[s] / n[s], 4) if n[s] else None for s in SURFACES},
                "travel_px": {w: {"median": round(float(np.median(t)), 2), "p90": round(float(np.quantile(t, 0.9)), 2),
                                  "max": round(float(t.max()), 2)} for w, t in travel.items() if len(t)},
                "shutter_copies_p90": {w: copies(float(np.quantile(t, 0.9))) for w, t in travel.items() if len(t)},
                "gap_between_copies_px_p90": {w: round(float(np.quantile(t, 0.9)) / max(1, copies(float(np.quantile(t, 0.9))) - 1), 2)
                                              for w, t in travel.items() if len(t)}}
        out[c] = cam
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--out", type=Path, default=SOURCE_ROOT / "results" / "checks" / "long_exposure")
    args = ap.parse_args()
    t0 = time.perf_counter()
    result = {"command": "python repro/probes/long_exposure.py " + f"--episodes {args.episodes} --every {args.every}",
              "gap_px": GAP_PX, "max_subframes": MAX_SUBFRAMES, "simulators": {}}
    for sim in SIMULATORS.names():
        parts = [measure(sim, task, args.episodes, args.every) for task in TASKS.names()]
        result["simulators"][sim] = summarise(parts)
        print(f"{sim}: done at {time.perf_counter() - t0:.0f} s", flush=True)
    result["provenance"] = provenance(episodes=args.episodes, every=args.every)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({s: {c: v["clips_from_ms"] for c, v in r.items()} for s, r in result["simulators"].items()}))


if __name__ == "__main__":
    main()
