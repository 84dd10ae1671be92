"""The shutter: what a camera integrates over its exposure window.

A sensor exposed for t ms records the scene's light over [now − t, now]; a moving arm leaves a
streak, a still scene one sharp image. `Shutter` approximates that integral with sub-frame
renders taken while the physics steps (`tick`, between physics chunks) and averaged in linear
light (`integrate`), before the sensor model adds noise and digitises (srg/camera.py).

Which sub-frames: a render is taken when the image has moved at least `gap_px` since the last
one (the projected motion of the points the caller tracks, the robot's links and the objects,
and of a few table points, which move in the image of a camera on the hand), so a still scene costs the one render at `now`, and a moving edge advances at
most about `gap_px` between sub-frames, up to `max_subframes` in a window. Each sub-frame
stands for the time around it (halfway to its neighbours), clipped to the window; the newest
render before the window stands for the window's start. At 170 ms the window reaches into the
previous control step, whose sub-frames are kept for it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from srg.camera import linear_of_codes
from srg.geometry import invert_transform

GAP_PX = 4.0  # the most an edge moves between two sub-frames, below the cap
MAX_SUBFRAMES = 4  # per exposure window and camera, the render at `now` included
TABLE_POINTS = np.array([[x, y, 0.0] for x in (0.35, 0.55, 0.75) for y in (-0.2, 0.0, 0.2)])


@dataclass
class _SubFrame:
    time: float
    linear: np.ndarray  # (H, W, 3) float32, linear light
    pixels: np.ndarray  # (P, 2) where the tracked points were in the image


class Shutter:
    """Sub-frames of one camera, for exposure windows ending at each observation."""

    def __init__(self, backend, camera: str, gap_px: float = GAP_PX, max_subframes: int = MAX_SUBFRAMES):
        self.backend, self.camera = backend, camera
        self.gap_px, self.max_subframes = float(gap_px), int(max_subframes)
        self.frames: list[_SubFrame] = []
        self.renders = 0  # sub-frames rendered (not counting the render at each observation)

    def reset(self) -> None:
        self.frames = []

    def _pixels(self, points: np.ndarray) -> np.ndarray:
        """Where the tracked world points ((P, 3)) are in the camera's image now ((P, 2); NaN
        behind it)."""
        b = self.backend
        points = np.concatenate([points, TABLE_POINTS])
        cam_T_world = invert_transform(b.camera_pose(self.camera))
        p = points @ cam_T_world[:3, :3].T + cam_T_world[:3, 3]
        K = b.camera_intrinsics(self.camera)
        z = np.where(p[:, 2] > 1e-3, p[:, 2], np.nan)
        return np.stack([K.fx * p[:, 0] / z + K.cx, K.fy * p[:, 1] / z + K.cy], 1)

    def tick(self, now: float, window_start: float, window_ms: float, points: np.ndarray) -> None:
        """Between physics chunks: render a sub-frame if `now` lies in the coming window and
        the image has moved `gap_px` since the last sub-frame, no closer than the cap allows.
        The window's first sub-frame cannot wait for motion within the window: it is taken
        when the image, moving as fast as it did since the last frame, would move `gap_px`
        before the window ends."""
        if now < window_start - 1e-9 or self.max_subframes < 2:
            return
        last = self.frames[-1] if self.frames else None
        pixels = self._pixels(points)
        if last is not None:
            moved = float(np.nanmax(np.linalg.norm(pixels - last.pixels, axis=1), initial=0.0))
            if last.time < window_start - 1e-9:  # nothing taken in this window yet
                end = window_start + window_ms / 1000.0
                moved *= (end - now) / max(now - last.time, 1e-9)
            elif now - last.time < window_ms / 1000.0 / self.max_subframes - 1e-9:
                return
            if moved < self.gap_px:
                return
        self._add(now, self.backend.render(self.camera, depth=False).rgb, pixels)
        self.renders += 1

    def _add(self, now: float, rgb: np.ndarray, pixels: np.ndarray) -> None:
        self.frames.append(_SubFrame(now, linear_of_codes(rgb), pixels))

    def integrate(self, now: float, rgb_now: np.ndarray, window_ms: float, points: np.ndarray) -> np.ndarray:
        """The mean linear image over [now − window, now], the render at `now` included; keeps
        what the next window may need and drops the rest."""
        self._add(now, rgb_now, self._pixels(points))
        start = now - window_ms / 1000.0
        before = [f for f in self.frames if f.time <= start + 1e-9]
        used = before[-1:] + [f for f in self.frames if f.time > start + 1e-9]
        if len(used) == 1:
            out = used[0].linear
        else:
            times = np.array([max(f.time, start) for f in used])
            edges = np.concatenate([[start], (times[1:] + times[:-1]) / 2, [now]])
            weights = np.diff(edges) / (now - start)
            out = sum(w * f.linear for w, f in zip(weights, used) if w > 0)
        # the next window, one control period on, starts after this one: what it may need is here
        self.frames = used
        return np.asarray(out, np.float32)
