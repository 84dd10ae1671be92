"""The exposure strip: one scene from both cameras at all ten exposures, side by side."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from srg.exposures import EXPOSURES_MS
from srg.files import atomic_path

LABEL_HEIGHT = 18


def _text(img: np.ndarray, text: str, x: int, y: int, scale: int) -> None:
    cv2.putText(img, text, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45 * scale, (0, 0, 0), 1, cv2.LINE_AA)


def exposure_strip(task: str, sim: str, out: Path, image_size=(120, 160), seed: int = 0, expert_steps: int = 9,
                   scale: int = 2) -> dict:
    """Run the expert `expert_steps` steps into episode `seed` once at each exposure (at step 9
    the arm swings across the front view and the table slides through the wrist view, so the
    long exposures streak both), and lay out what both cameras record then: each exposure's
    window of sub-frames through the sensor model, as a sweep's policy sees it. Rows are labelled by camera, columns by exposure,
    the whole by simulator and task."""
    from srg.env import make_env

    env = make_env(task, sim, image_size=image_size)
    columns, subframes = [], {}
    try:
        for t in EXPOSURES_MS:
            obs, _ = env.reset(seed=seed, options={"exposure_ms": t})
            expert = env.task.expert(np.random.default_rng(seed))
            expert.reset(env.backend, env.initial_state.target)
            for shutter in env.shutters.values():
                shutter.renders = 0
            for _ in range(expert_steps):
                obs, *_ = env.step(expert.act(env.backend))
            subframes[str(t)] = {c: s.renders for c, s in env.shutters.items()}
            col = np.concatenate([obs["front_rgb"], obs["wrist_rgb"]], axis=0)
            col = cv2.resize(col, (col.shape[1] * scale, col.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
            label = np.full((LABEL_HEIGHT * scale, col.shape[1], 3), 255, np.uint8)
            _text(label, f"{t} ms", 6, LABEL_HEIGHT * scale - 10, scale)
            columns.append(np.concatenate([label, col], axis=0))
            columns.append(np.full((columns[-1].shape[0], 2 * scale, 3), 255, np.uint8))
    finally:
        env.close()
    body = np.concatenate(columns[:-1], axis=1)
    # a margin on the left names the rows, a band on top names the simulator and the task
    H = image_size[0] * scale
    margin = np.full((body.shape[0], 36 * scale, 3), 255, np.uint8)
    for i, name in enumerate(("front", "wrist")):
        _text(margin, name, 4, LABEL_HEIGHT * scale + i * H + H // 2, scale)
    body = np.concatenate([margin, body], axis=1)
    title = np.full((LABEL_HEIGHT * scale, body.shape[1], 3), 255, np.uint8)
    _text(title, f"{sim} - {task} - trial seed {seed}, expert step {expert_steps}", 6, LABEL_HEIGHT * scale - 10, scale)
    strip = np.concatenate([title, body], axis=0)
    out = Path(out)
    with atomic_path(out) as tmp:
        if not cv2.imwrite(str(tmp), strip[..., ::-1]):
            raise OSError(f"could not write {out}")
    return {"out": str(out), "task": task, "sim": sim, "seed": seed, "exposures_ms": list(EXPOSURES_MS),
            "subframes_rendered": subframes, "size": [int(strip.shape[1]), int(strip.shape[0])]}
