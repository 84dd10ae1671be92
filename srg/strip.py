"""The exposure strip: one scene from both cameras at all ten exposures, side by side."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from srg.camera import EXPOSURES_MS, expose
from srg.files import atomic_path

LABEL_HEIGHT = 18


def exposure_strip(task: str, sim: str, out: Path, image_size=(120, 160), seed: int = 0, expert_steps: int = 12,
                   scale: int = 2) -> dict:
    """Run the expert `expert_steps` steps into episode `seed` (the gripper on its way down, so
    the wrist camera moves and blurs), then expose that one frame pair at every exposure."""
    from srg.env import make_env

    env = make_env(task, sim, image_size=image_size)
    try:
        env.reset(seed=seed)
        expert = env.task.expert(np.random.default_rng(seed))
        expert.reset(env.backend)
        for _ in range(expert_steps):
            env.step(expert.act(env.backend))
        front, wrist, motion = env.frames["front"].rgb, env.frames["wrist"].rgb, env.wrist_motion_px
    finally:
        env.close()
    columns = []
    for t in EXPOSURES_MS:
        rng = np.random.default_rng(np.random.SeedSequence([seed, int(t)]))
        f = expose(front, t, rng)
        w = expose(wrist, t, rng, motion_px=motion)
        col = np.concatenate([f, w], axis=0)
        col = cv2.resize(col, (col.shape[1] * scale, col.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
        label = np.full((LABEL_HEIGHT * scale, col.shape[1], 3), 255, np.uint8)
        cv2.putText(label, f"{t} ms", (6, LABEL_HEIGHT * scale - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale,
                    (0, 0, 0), 1, cv2.LINE_AA)
        columns.append(np.concatenate([label, col], axis=0))
        columns.append(np.full((columns[-1].shape[0], 2 * scale, 3), 255, np.uint8))
    strip = np.concatenate(columns[:-1], axis=1)
    out = Path(out)
    with atomic_path(out) as tmp:
        if not cv2.imwrite(str(tmp), strip[..., ::-1]):
            raise OSError(f"could not write {out}")
    return {"out": str(out), "task": task, "sim": sim, "seed": seed, "exposures_ms": list(EXPOSURES_MS),
            "wrist_motion_px": [round(v, 2) for v in motion], "size": [int(strip.shape[1]), int(strip.shape[0])]}
