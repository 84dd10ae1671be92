import numpy as np
import pytest

from srg.camera import expose, image_motion_px, motion_blur_kernel
from srg.exposures import EXPOSURES_MS, check_exposure
from srg.geometry import look_at, make_transform
from srg.sim.scene import Intrinsics


@pytest.fixture(scope="module")
def scene_image():
    """A rendered front view: the real mix of bright desk, red blocks, white robot and shadow."""
    import srg

    env = srg.make_env("pickbig", "mujoco")
    env.reset(seed=0)
    img = env.frames["front"].rgb.copy()
    env.close()
    return img


def test_mean_brightness_rises_with_exposure(scene_image):
    means = [expose(scene_image, t, np.random.default_rng(0)).mean() for t in EXPOSURES_MS]
    assert np.all(np.diff(means) > 0)
    assert means[0] < 0.4 * means[EXPOSURES_MS.index(100)]  # 10 ms is dark


def test_saturation_grows_toward_170(scene_image):
    sat = [(expose(scene_image, t, np.random.default_rng(0)) == 255).any(-1).mean() for t in EXPOSURES_MS]
    assert np.all(np.diff(sat) >= 0)
    assert sat[EXPOSURES_MS.index(100)] < 0.02 and sat[-1] > 0.3 and sat[-2] > 0.3  # 160-170 clip the desk


def test_relative_noise_grows_toward_10_ms():
    flat = np.full((64, 64, 3), 150, np.uint8)
    rel = []
    for t in EXPOSURES_MS:
        out = expose(flat, t, np.random.default_rng(1)).astype(float)
        rel.append(out.std() / out.mean())
    assert rel[0] > 2 * rel[EXPOSURES_MS.index(100)]
    assert np.all(np.diff(rel[:6]) < 0)  # until clipping flattens it


def test_same_seed_same_image(scene_image):
    a = expose(scene_image, 40, np.random.default_rng(7), motion_px=(3.0, 1.0))
    b = expose(scene_image, 40, np.random.default_rng(7), motion_px=(3.0, 1.0))
    c = expose(scene_image, 40, np.random.default_rng(8), motion_px=(3.0, 1.0))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_batched_matches_shape_and_dtype(scene_image):
    batch = np.stack([scene_image] * 3)
    out = expose(batch, 60, np.random.default_rng(0))
    assert out.shape == batch.shape and out.dtype == np.uint8


def test_motion_blur_grows_with_exposure_and_motion():
    img = np.zeros((40, 40, 3), np.uint8)
    img[:, 20] = 255  # a vertical line, smeared by horizontal motion
    rng = lambda: np.random.default_rng(0)
    width = lambda out: int((out[20].max(-1) > 40).sum())
    still = width(expose(img, 100, rng()))
    short = width(expose(img, 40, rng(), motion_px=(10.0, 0.0)))
    long = width(expose(img, 170, rng(), motion_px=(10.0, 0.0)))
    assert still <= 1 < short < long
    assert motion_blur_kernel(0.3, 0.2) is None
    assert np.isclose(motion_blur_kernel(5, 3).sum(), 1.0)


def test_image_motion_of_a_moving_camera():
    K = Intrinsics(100, 100, 49.5, 49.5, 100, 100)
    T0 = look_at((0, 0, 1), (0, 0, 0), up=(0, 1, 0))
    T1 = make_transform(T0[:3, 3] + [0.01, 0, 0], T0[:3, :3])  # 1 cm sideways at 1 m depth
    dx, dy = image_motion_px(K, T0, T1, 1.0)
    assert np.hypot(dx, dy) == pytest.approx(1.0, abs=1e-6)
    assert image_motion_px(K, T0, T0, 1.0) == (0.0, 0.0)


@pytest.mark.parametrize("bad", [0, -5, 1000.5, float("nan")])
def test_exposure_out_of_range_is_an_error(bad):
    with pytest.raises(ValueError, match="exposure"):
        check_exposure(bad)
    with pytest.raises(ValueError):
        expose(np.zeros((4, 4, 3), np.uint8), bad, np.random.default_rng(0))


def test_the_sensor_digitises_finely_before_the_tone_curve():
    """A dark-to-light gradient at 10 ms: digitised at 12 bits and tone-mapped afterwards, the
    8-bit output reaches nearly every code up to the brightest it can (~89: the render's white
    fills a tenth of the well), where an 8-bit ADC before the curve reached 29."""
    import numpy as np

    from srg.camera import DEFAULT_SENSOR, SensorParams, expose

    gradient = np.tile(np.arange(256, dtype=np.uint8)[None, :, None], (64, 1, 3))
    fine = expose(gradient, 10, np.random.default_rng(0))
    coarse = expose(gradient, 10, np.random.default_rng(0), params=SensorParams(adc_bits=8))
    assert DEFAULT_SENSOR.adc_bits == 12
    assert len(np.unique(coarse)) <= 29
    assert len(np.unique(fine)) >= 0.9 * (int(fine.max()) + 1) and len(np.unique(fine)) > 3 * 29
