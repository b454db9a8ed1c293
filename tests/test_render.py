"""Rendering draws the corridor to scale and the robot where it is: pixel checks on rgb_array
frames against hand-computed positions (600 px for the 800 px corridor, a 12 px margin)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from corridor_rl.kernels import frozen_discs
from corridor_rl.sim import render
from corridor_rl.sim.env import CorridorEnv
from corridor_rl.sim.render import CorridorRenderer

SCALE = 0.75  # 600 / 800, by hand
MARGIN = 12


def pixel(x, y):
    """(row, column) of corridor point (x, y) in a default frame, by hand."""
    return MARGIN + (800 - y) * SCALE, MARGIN + x * SCALE


def colour_mask(frame, colour):
    return np.all(frame == np.array(colour, dtype=np.uint8), axis=-1)


def frame_at(x, y, heading):
    env = CorridorEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.pose = (x, y, heading)
    return env.render()


def test_frame_size_and_type():
    frame = frame_at(150, 40, 0)
    assert frame.dtype == np.uint8
    assert frame.shape == (600 + 2 * MARGIN, round(300 * SCALE) + 2 * MARGIN, 3)


@pytest.mark.parametrize("x, y", [(150, 400), (20, 60), (280, 700), (75.5, 123.25)])
def test_robot_disc_is_centred_on_its_position(x, y):
    frame = frame_at(x, y, 1.0)
    disc = colour_mask(frame, render.ROBOT) | colour_mask(frame, render.HEADING)
    rows, cols = np.nonzero(disc)
    row, col = pixel(x, y)
    assert abs(rows.mean() - row) < 1.0 and abs(cols.mean() - col) < 1.0
    # The disc is to scale: radius 10 px in the corridor, 7.5 on screen (area pi r^2).
    assert abs(disc.sum() - math.pi * (10 * SCALE) ** 2) < 0.2 * math.pi * (10 * SCALE) ** 2
    assert rows.max() - rows.min() <= 2 * 10 * SCALE + 1


@pytest.mark.parametrize(
    "heading, d_row, d_col", [(0, 0, 1), (math.pi / 2, -1, 0), (math.pi, 0, -1)]
)
def test_heading_line_points_along_the_heading(heading, d_row, d_col):
    frame = frame_at(150, 400, heading)
    row, col = (round(v) for v in pixel(150, 400))
    ahead = frame[row + 5 * d_row, col + 5 * d_col]
    behind = frame[row - 5 * d_row, col - 5 * d_col]
    assert tuple(ahead) == render.HEADING
    assert tuple(behind) == render.ROBOT


def test_robot_is_drawn_where_it_is_and_nowhere_else():
    env = CorridorEnv(render_mode="rgb_array")
    env.reset(seed=0, options={"heading": math.pi / 2})
    for _ in range(20):
        env.step(11)  # straight up: 200 px
    frame = env.render()
    x, y, _ = env.pose
    assert (x, y) == pytest.approx((150, 240))
    rows, _ = np.nonzero(colour_mask(frame, render.ROBOT))
    assert abs(rows.mean() - pixel(150, 240)[0]) < 1.0
    start_row, start_col = (round(v) for v in pixel(150, 40))
    assert tuple(frame[start_row - 3, start_col - 3]) != render.ROBOT
    # The trail runs from the start to the robot.
    mid_row, mid_col = (round(v) for v in pixel(150, 140))
    assert colour_mask(
        frame[mid_row - 1 : mid_row + 2, mid_col - 1 : mid_col + 2], render.TRAIL
    ).any()


def test_walls_reward_area_and_background():
    frame = frame_at(150, 40, 0)
    r, c = (round(v) for v in pixel(150, 780))
    assert tuple(frame[r, c]) == render.REWARD  # y >= 750
    r, c = (round(v) for v in pixel(150, 740))
    assert tuple(frame[r, c]) == render.BACKGROUND
    r, c = (round(v) for v in pixel(150, 400))
    assert tuple(frame[r, MARGIN - 2]) == render.WALL  # left wall, just outside x = 0
    assert tuple(frame[r, MARGIN + 225 + 1]) == render.WALL  # right wall, just outside x = 300
    assert tuple(frame[MARGIN - 2, c]) == render.WALL  # the far end
    assert tuple(frame[MARGIN + 600 + 1, c]) == render.WALL  # the start wall


def test_obstacles_are_drawn_when_the_geometry_has_them():
    discs = frozen_discs([(100.0, 300.0, 20.0), (0.0, 500.0, 30.0)])
    frame = CorridorRenderer(CorridorEnv().geometry._replace(obstacles=discs), (150, 40)).draw(
        (150, 40, 0)
    )
    r, c = (round(v) for v in pixel(100, 300))
    assert tuple(frame[r, c]) == render.OBSTACLE
    r, c = (round(v) for v in pixel(100 + 25, 300))  # outside its 20 px radius
    assert tuple(frame[r, c]) == render.BACKGROUND
    r, c = (round(v) for v in pixel(10, 500))  # the buttress reaching into the left wall
    assert tuple(frame[r, c]) == render.OBSTACLE
    plain = CorridorRenderer(CorridorEnv().geometry, (150, 40)).draw((150, 40, 0))
    assert not colour_mask(plain, render.OBSTACLE).any()


def test_the_environment_renders_its_obstacles():
    env = CorridorEnv(render_mode="rgb_array", obstacles=[[150, 400, 50]])
    env.reset(seed=0)
    frame = env.render()
    r, c = (round(v) for v in pixel(150, 400))
    assert tuple(frame[r, c]) == render.OBSTACLE
    r, c = (round(v) for v in pixel(150, 400 + 55))  # just outside the pillar
    assert tuple(frame[r, c]) == render.BACKGROUND


def test_check_env_passes_with_rendering():
    check_env(CorridorEnv(render_mode="rgb_array"))


def test_human_mode_opens_a_window_headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = CorridorEnv(render_mode="human")
    env.metadata = {**env.metadata, "render_fps": 1000}
    env.reset(seed=0)
    env.step(11)
    assert env.render() is None
    env.close()


def test_unknown_render_mode_is_refused():
    with pytest.raises(ValueError, match="render_mode='ansi'"):
        CorridorEnv(render_mode="ansi")


def test_rendering_does_not_change_the_dynamics():
    a, b = CorridorEnv(), CorridorEnv(render_mode="rgb_array")
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    for action in [0, 3, 11, 11, 7, 2] * 5:
        oa, *_ = a.step(action)
        ob, *_ = b.step(action)
        b.render()
        assert np.array_equal(oa, ob)
