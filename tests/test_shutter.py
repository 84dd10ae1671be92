"""The exposure window: sub-frames only where the image moves, a window's mean weighted to one,
and nothing but the one render for a still scene."""

import numpy as np
import pytest

import srg
from srg.camera import linear_of_codes, linear_to_rgb8
from srg.sim.robot import top_down_quat

from conftest import SMALL_IMAGE


def test_the_tone_curve_tables_round_trip_every_code():
    codes = np.arange(256, dtype=np.uint8)
    assert np.array_equal(linear_to_rgb8(linear_of_codes(codes)), codes)


def test_a_still_scene_costs_one_render_and_is_the_render(sim_name):
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE, exposure_ms=None)
    try:
        env.reset(seed=0)
        hold = np.concatenate([*env.tcp_pose(), [0.0]])
        for _ in range(4):  # let the arm settle on its own pose
            env.step(hold)
        for s in env.shutters.values():
            s.renders = 0
        obs, *_ = env.step(hold)
        assert all(s.renders == 0 for s in env.shutters.values())
        assert np.array_equal(obs["front_rgb"], env.frames["front"].rgb)
    finally:
        env.close()


@pytest.mark.parametrize("exposure_ms", [10, 100, 170])
def test_a_moving_arm_is_integrated_over_its_window_within_the_cap(sim_name, exposure_ms):
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE, exposure_ms=exposure_ms)
    try:
        env.reset(seed=1)
        target = np.concatenate([[0.45, 0.25, 0.25], top_down_quat(0.8), [0.0]])
        per_step = []
        for _ in range(6):  # a long reach: the arm moves in both images
            before = sum(s.renders for s in env.shutters.values())
            env.step(target)
            per_step.append(sum(s.renders for s in env.shutters.values()) - before)
            for s in env.shutters.values():
                window = [f for f in s.frames if f.time >= env.backend.sim_time - exposure_ms / 1000 - 1e-9]
                assert len(window) <= s.max_subframes + 1  # the cap, and the newest frame before the window
        assert max(per_step) > 0
    finally:
        env.close()


def test_a_window_of_equal_frames_averages_to_that_frame(sim_name):
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE, exposure_ms=170)
    try:
        env.reset(seed=0)
        shutter = env.shutters["front"]
        grey = np.full((*SMALL_IMAGE, 3), 90, np.uint8)
        shutter.reset()
        points = env._tracked_points()
        for t in (0.0, 0.03, 0.07, 0.12):
            shutter._add(t, grey, shutter._pixels(points))
        out = shutter.integrate(0.17, grey, 170, points)
        assert np.allclose(out, linear_of_codes(grey), atol=1e-6)
    finally:
        env.close()


def test_the_same_episode_records_the_same_images(sim_name):
    env = srg.make_env("pickbig", sim_name, image_size=SMALL_IMAGE, exposure_ms=140)
    try:
        runs = []
        for _ in range(2):
            env.reset(seed=3)
            expert = env.task.expert(np.random.default_rng(3))
            expert.reset(env.backend, env.initial_state.target)
            runs.append([env.step(expert.act(env.backend))[0]["wrist_rgb"] for _ in range(8)])
        assert all(np.array_equal(a, b) for a, b in zip(*runs))
    finally:
        env.close()
