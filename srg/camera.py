"""The camera sensor model: what the cameras record at an exposure of t milliseconds.

The renderer's image is taken as the camera's noise-free output at the nominal exposure
(100 ms). For an exposure of t ms the model

1. linearises the image with the inverse of the camera's tone curve (sRGB),
2. blurs the wrist camera along its own image motion, over the fraction of the control period
   that the shutter is open (t / 100 ms of the motion between two frames),
3. converts to photo-electrons, scaled by t / 100: at 100 ms a linear value of 1 (the render's
   white) exactly fills the well, so the nominal image is the render plus noise,
4. adds photon shot noise (Poisson, drawn as a Gaussian with variance equal to the signal) and
   read noise (Gaussian, in electrons), so the relative noise grows as the signal shrinks,
5. clips at the full well,
6. digitises linearly at 12 bits (the full well to code 4095), as real sensors do at 10-12
   bits, and
7. applies the tone curve to those codes and rounds to the 8-bit output image. Tone-mapping
   after a fine ADC keeps the shadows' gradations: an 8-bit ADC before the curve left only 29
   reachable output codes at 10 ms.

Calibration (numbers chosen so the ten exposures span what the paper's robot saw):
- `full_well_e = 4500`: a 1.4 um pixel (the size of the colour sensors on common RGB-D heads).
  At 10 ms the lit table collects ~270 e-, ~250 ADC codes, and the dark surfaces a few tens:
  10 ms is dark and visibly noisy (shot noise, ~16 e- on the table), not posterised.
- `read_noise_e = 3`: typical of such sensors; it dominates only in the deepest shadows.
- With the well filled by the render's white at 100 ms, a surface clips at t ms once its code
  exceeds 255 * srgb(100 / t): 235 at 120 ms, 219 at 140 ms, 207 at 160 ms, 202 at 170 ms. The
  scene's light (srg/sim/scene.py: ambient 0.38, diffuse 0.69) renders the lit desk top at ~212
  in MuJoCo (~225 in PyBullet) and the white robot near 255, so the desk clips at 160-170 ms
  (in PyBullet's brighter render from 140 ms) and the robot from ~110 ms, while at 100 ms
  nothing but the render's own whites sits at the top code.
- Wrist motion blur follows the measured camera motion; nothing is blurred on a still camera.

Everything is vectorised numpy and seeded by the caller's `numpy.random.Generator`, so the
same seed gives the same image in both simulators.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from srg.exposures import NOMINAL_EXPOSURE_MS, check_exposure


@dataclass(frozen=True)
class SensorParams:
    full_well_e: float = 4500.0
    read_noise_e: float = 3.0
    adc_bits: int = 12
    max_blur_px: float = 31.0  # longest motion-blur streak; beyond that the frame is unusable anyway


DEFAULT_SENSOR = SensorParams()


def srgb_to_linear(v: np.ndarray) -> np.ndarray:
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.maximum(x, 0.0031308), 1 / 2.4) - 0.055)


# 8-bit lookup tables: the tone curve is applied to integer codes, so a table is exact and fast.
_LINEAR_OF_CODE = srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)


def linear_of_codes(rgb: np.ndarray) -> np.ndarray:
    """8-bit sRGB codes -> linear light (float32), by table."""
    return _LINEAR_OF_CODE[rgb]


@lru_cache(maxsize=4)
def _srgb_code_of_linear_code(bits: int) -> np.ndarray:
    levels = 2 ** bits - 1
    return np.round(255.0 * linear_to_srgb(np.arange(levels + 1) / levels)).astype(np.uint8)


def motion_blur_kernel(dx: float, dy: float) -> np.ndarray | None:
    """Normalised line kernel along (dx, dy) pixels, or None when the streak is under a pixel."""
    length = float(np.hypot(dx, dy))
    if length < 1.0:
        return None
    size = int(np.ceil(length)) | 1  # odd, so the streak is centred on the pixel
    k = np.zeros((size, size), np.float32)
    c = size // 2
    n = max(2, int(np.ceil(length * 2)))
    for s in np.linspace(-0.5, 0.5, n):
        x, y = c + s * dx, c + s * dy
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        for xi, yi, w in ((x0, y0, (1 - fx) * (1 - fy)), (x0 + 1, y0, fx * (1 - fy)),
                          (x0, y0 + 1, (1 - fx) * fy), (x0 + 1, y0 + 1, fx * fy)):
            if 0 <= xi < size and 0 <= yi < size:
                k[yi, xi] += w
    return k / k.sum()


def expose(rgb: np.ndarray, exposure_ms: float, rng: np.random.Generator,
           motion_px: tuple[float, float] | None = None, params: SensorParams = DEFAULT_SENSOR) -> np.ndarray:
    """The camera's 8-bit image at `exposure_ms` of a render taken at the nominal exposure.

    rgb: (H, W, 3) or (N, H, W, 3) uint8. motion_px: the image motion (dx, dy) in pixels over
    one nominal exposure (100 ms), for the wrist camera; the streak is that times t / 100.
    """
    if rgb.dtype != np.uint8 or rgb.shape[-1] != 3:
        raise ValueError(f"expected uint8 images with 3 channels, got {rgb.dtype} {rgb.shape}")
    return expose_linear(_LINEAR_OF_CODE[rgb], exposure_ms, rng, motion_px, params)


def expose_linear(linear: np.ndarray, exposure_ms: float, rng: np.random.Generator,
                  motion_px: tuple[float, float] | None = None, params: SensorParams = DEFAULT_SENSOR) -> np.ndarray:
    """`expose` of an image already in linear light (float, 1 = the render's white), such as
    the mean of an exposure window's sub-frames (srg/shutter.py)."""
    t = check_exposure(exposure_ms)
    linear = np.asarray(linear, np.float32)
    if motion_px is not None:
        scale = t / NOMINAL_EXPOSURE_MS
        dx, dy = motion_px[0] * scale, motion_px[1] * scale
        length = np.hypot(dx, dy)
        if length > params.max_blur_px:
            dx, dy = dx * params.max_blur_px / length, dy * params.max_blur_px / length
        kernel = motion_blur_kernel(dx, dy)
        if kernel is not None:
            shape = linear.shape
            frames = linear.reshape(-1, *shape[-3:])
            linear = np.stack([cv2.filter2D(f, -1, kernel, borderType=cv2.BORDER_REFLECT) for f in frames]).reshape(shape)
    electrons = linear * np.float32(params.full_well_e * t / NOMINAL_EXPOSURE_MS)
    noise_sd = np.sqrt(electrons + np.float32(params.read_noise_e ** 2))
    electrons = electrons + noise_sd * rng.standard_normal(electrons.shape, dtype=np.float32)
    levels = 2 ** params.adc_bits - 1
    codes = np.clip(np.rint(electrons * np.float32(levels / params.full_well_e)), 0, levels).astype(np.int32)
    return _srgb_code_of_linear_code(params.adc_bits)[codes]


def linear_to_rgb8(linear: np.ndarray) -> np.ndarray:
    """A linear image back to 8-bit sRGB, without noise: the nominal image of a window."""
    return np.round(255.0 * linear_to_srgb(np.clip(linear, 0.0, 1.0))).astype(np.uint8)


def image_motion_px(intrinsics, cam_T_prev: np.ndarray, cam_T_now: np.ndarray, depth_m: float) -> tuple[float, float]:
    """Pixel motion of the image centre, at the scene depth, between two camera poses
    (world-from-camera, OpenCV axes); used for the wrist camera's motion blur."""
    from srg.geometry import invert_transform, transform_points

    centre = np.array([0.0, 0.0, depth_m])
    world = transform_points(cam_T_now, centre[None])[0]
    p = transform_points(invert_transform(cam_T_prev), world[None])[0]
    if p[2] <= 1e-3:
        return (0.0, 0.0)
    u = intrinsics.fx * p[0] / p[2] + intrinsics.cx
    v = intrinsics.fy * p[1] / p[2] + intrinsics.cy
    return (float(intrinsics.cx - u), float(intrinsics.cy - v))
