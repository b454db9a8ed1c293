"""The corridor simulator (docs/design.md §1) against geometry worked out by hand."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import corridor_rl  # noqa: F401  (registers corridor_rl/Corridor-v0)
from corridor_rl.sim.env import (
    CorridorEnv,
    blocked_actions,
    is_blocked,
    move,
    observe,
    optimal_steps,
)

DEG = math.pi / 180.0


def placed(x: float, y: float, heading: float, **kwargs) -> CorridorEnv:
    env = CorridorEnv(**kwargs)
    env.reset(seed=0)
    env.pose = (x, y, heading)
    return env


def angle_diff(a: float, b: float) -> float:
    """Smallest absolute difference between two headings, in radians."""
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


# -- Gymnasium conformance ------------------------------------------------------------------------


@pytest.mark.filterwarnings("error")  # gymnasium's checker warns rather than fails: no warnings
@pytest.mark.parametrize(
    "kwargs",
    [{}, {"width": 100, "length": 200, "n_actions": 8, "start_x": 50, "start_y": 20}],
)
def test_check_env_passes(kwargs):
    check_env(gym.make("corridor_rl/Corridor-v0", **kwargs).unwrapped)


def test_check_env_passes_on_a_bare_instance():
    with pytest.warns(UserWarning, match="spec"):  # only the note that it was not made by make()
        check_env(CorridorEnv())


def test_make_registered_env_has_one_time_limit():
    # The time limit is the env's own max_steps; the registration adds no TimeLimit wrapper.
    env = gym.make("corridor_rl/Corridor-v0")
    assert env.spec.max_episode_steps is None
    assert isinstance(env.unwrapped, CorridorEnv)
    assert env.unwrapped.max_steps == 2000
    assert env.observation_space == gym.spaces.Box(0.0, 1.0, (3,), np.float64)
    assert env.action_space == gym.spaces.Discrete(12)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert set(info) >= {"bumped", "pose", "steps"}


def test_registered_env_truncates_at_its_max_steps():
    env = gym.make("corridor_rl/Corridor-v0", max_steps=7)
    env.reset(seed=0)
    for t in range(1, 8):
        # action 5 turns by 180 degrees: the robot shuffles back and forth, never reaching the goal
        _, _, terminated, truncated, _ = env.step(5)
        assert not terminated
        assert truncated == (t == 7)


# -- Dynamics -------------------------------------------------------------------------------------


@pytest.mark.parametrize("action", range(12))
def test_heading_after_each_action(action):
    env = placed(150.0, 400.0, 0.0)
    _, _, _, _, info = env.step(action)
    expected = ((action + 1) * 30 * DEG) % (2 * math.pi)
    assert angle_diff(info["pose"][2], expected) < 1e-12
    # and from a non-zero heading, 100 degrees
    env.pose = (150.0, 400.0, 100 * DEG)
    _, _, _, _, info = env.step(action)
    assert angle_diff(info["pose"][2], 100 * DEG + (action + 1) * 30 * DEG) < 1e-12
    assert 0.0 <= info["pose"][2] < 2 * math.pi


@pytest.mark.parametrize(
    ("action", "dx", "dy"),
    [
        (2, 0.0, 10.0),  # +90 degrees: straight down the corridor
        (11, 10.0, 0.0),  # +360 degrees: straight on, towards the right wall
        (5, -10.0, 0.0),  # +180 degrees: towards the left wall
        (8, 0.0, -10.0),  # +270 degrees: back towards the start wall
        (0, 10 * math.sqrt(3) / 2, 5.0),  # +30 degrees
        (3, -5.0, 10 * math.sqrt(3) / 2),  # +120 degrees
    ],
)
def test_position_after_a_step(action, dx, dy):
    env = placed(150.0, 400.0, 0.0)
    obs, reward, terminated, truncated, info = env.step(action)
    x, y, _ = info["pose"]
    assert x == pytest.approx(150.0 + dx, abs=1e-9)
    assert y == pytest.approx(400.0 + dy, abs=1e-9)
    assert (reward, terminated, truncated, info["bumped"], info["steps"]) == (
        0.0,
        False,
        False,
        False,
        1,
    )
    assert env.pose == info["pose"]
    np.testing.assert_allclose(obs, observe(x, y, info["pose"][2], env.geometry))


@pytest.mark.parametrize(
    ("x", "y", "heading", "action", "wall"),
    [
        (15.0, 400.0, 0.0, 5, "left"),  # turns to 180 degrees, x' = 5 < r
        (285.0, 400.0, math.pi, 5, "right"),  # turns to 0 degrees, x' = 295 > W - r
        (150.0, 15.0, 0.0, 8, "start"),  # turns to 270 degrees, y' = 5 < r
        (12.0, 12.0, 0.0, 6, "corner"),  # turns to 210 degrees, both x' and y' < r
    ],
)
def test_blocked_move_turns_but_stays(x, y, heading, action, wall):
    env = placed(x, y, heading)
    obs, reward, terminated, truncated, info = env.step(action)
    new_heading = (heading + (action + 1) * 30 * DEG) % (2 * math.pi)
    assert info["bumped"], wall
    assert info["pose"][:2] == (x, y)
    assert angle_diff(info["pose"][2], new_heading) < 1e-12
    assert (reward, terminated, truncated) == (0.0, False, False)
    assert info["steps"] == 1
    np.testing.assert_allclose(obs, observe(x, y, new_heading, env.geometry))


@pytest.mark.parametrize(
    ("x", "y", "heading", "action"),
    [
        (20.0, 400.0, 0.0, 5),  # x' = 10 = r exactly: touching the left wall is allowed
        (280.0, 400.0, math.pi, 5),  # x' = 290 = W - r
        (150.0, 20.0, math.pi / 2, 5),  # turns to 270 degrees, y' = 10 = r
    ],
)
def test_touching_a_wall_is_not_a_bump(x, y, heading, action):
    env = placed(x, y, heading)
    _, _, _, _, info = env.step(action)
    assert not info["bumped"]
    assert info["pose"][:2] != (x, y)


def test_far_end_is_not_a_wall():
    # The robot may drive into the reward area right up to y = L (the step ends the episode).
    env = placed(150.0, 795.0, 0.0)
    _, reward, terminated, _, info = env.step(2)
    assert not info["bumped"] and terminated and reward == 10.0


def test_reaching_the_reward_area_terminates_with_the_goal_reward():
    env = placed(150.0, 745.0, 0.0)
    _, reward, terminated, truncated, info = env.step(2)
    assert info["pose"][1] == pytest.approx(755.0)
    assert (reward, terminated, truncated) == (10.0, True, False)


def test_reward_area_boundary_is_inclusive():
    env = placed(150.0, 740.0, 0.0)
    _, reward, terminated, _, info = env.step(2)
    assert info["pose"][1] == 750.0  # y' = L - reward_depth exactly
    assert terminated and reward == 10.0
    env = placed(150.0, 739.0, 0.0)
    _, reward, terminated, _, _ = env.step(2)  # y' = 749
    assert not terminated and reward == 0.0


def test_goal_reward_is_configurable():
    env = placed(150.0, 745.0, 0.0, goal_reward=3.5)
    _, reward, terminated, _, _ = env.step(2)
    assert terminated and reward == 3.5


def test_truncation_at_max_steps():
    env = CorridorEnv(max_steps=5)
    env.reset(seed=0)
    for t in range(1, 6):
        _, reward, terminated, truncated, info = env.step(5)
        assert info["steps"] == t
        assert not terminated and reward == 0.0
        assert truncated == (t == 5)


def test_termination_on_the_last_step_is_not_truncation():
    env = CorridorEnv(max_steps=1)
    env.reset(seed=0)
    env.pose = (150.0, 745.0, 0.0)
    _, _, terminated, truncated, _ = env.step(2)
    assert terminated and not truncated


def test_reset_restores_the_start_pose_and_step_count():
    env = CorridorEnv()
    env.reset(seed=1)
    for _ in range(3):
        env.step(2)
    obs, info = env.reset()
    assert info["pose"][:2] == (150.0, 40.0)
    assert info["steps"] == 0 and not info["bumped"]
    assert 0.0 <= info["pose"][2] < 2 * math.pi
    np.testing.assert_allclose(obs[:2], [(800 - 40) / 800, 150 / 300])


def test_straight_run_takes_the_optimal_number_of_steps():
    env = CorridorEnv()
    env.reset(seed=0)
    env.pose = (150.0, 40.0, math.pi / 2)
    steps, terminated = 0, False
    while not terminated and steps < 100:
        _, reward, terminated, _, _ = env.step(11)  # 360 degrees: straight on
        steps += 1
    assert steps == optimal_steps(env.geometry, env.start_y) == 71
    assert reward == 10.0


def test_optimal_steps_formula():
    assert optimal_steps(CorridorEnv().geometry, 40.0) == 71
    # ceil((L - depth - start_y) / v) worked out by hand for other corridors
    short = CorridorEnv(length=100, reward_depth=10, speed=7).geometry
    assert optimal_steps(short, 20.0) == 10  # 70/7
    assert optimal_steps(short, 19.0) == 11  # 71/7


def test_robot_never_leaves_the_corridor():
    env = CorridorEnv()
    rng = np.random.default_rng(5)
    env.reset(seed=5)
    r = env.geometry.robot_radius
    for _ in range(3000):
        _, _, terminated, truncated, info = env.step(int(rng.integers(12)))
        x, y, _ = info["pose"]
        assert r <= x <= 300 - r and y >= r
        if terminated or truncated:
            env.reset()


# -- Observations ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("x", "y", "heading", "expected"),
    [
        # centre line, facing the target: theta = 0.5
        (150.0, 400.0, math.pi / 2, (0.5, 0.5, 0.5)),
        # left half: bearing atan2(100, 100) = 45 deg; facing +y the target is 45 deg to the right
        (50.0, 700.0, math.pi / 2, (1 / 8, 1 / 6, (45 - 90 + 180) / 360)),
        # right half: bearing atan2(100, -100) = 135 deg; the target is 45 deg to the left
        (250.0, 700.0, math.pi / 2, (1 / 8, 5 / 6, (135 - 90 + 180) / 360)),
        # facing the left wall on the centre line: the target is 90 deg to the right
        (150.0, 400.0, math.pi, (0.5, 0.5, (90 - 180 + 180) / 360)),
        # facing the right wall: 90 deg to the left
        (150.0, 400.0, 0.0, (0.5, 0.5, (90 - 0 + 180) / 360)),
        # wrap-around: bearing 45 deg, heading 270 deg, 45 - 270 + 180 = -45 -> 315 deg
        (50.0, 700.0, 3 * math.pi / 2, (1 / 8, 1 / 6, 315 / 360)),
        # wrap-around on the other side: bearing 135 deg, heading 330 deg, -15 -> 345 deg
        (250.0, 700.0, 330 * DEG, (1 / 8, 5 / 6, 345 / 360)),
        # a pose on the start wall's margin, at the left edge
        (10.0, 10.0, math.pi / 2, (790 / 800, 10 / 300, None)),
    ],
)
def test_observation_at_known_poses(x, y, heading, expected):
    env = placed(x, y, heading)
    d, w, theta = expected
    if theta is None:
        bearing = math.atan2(790.0, 140.0)  # computed here from the target (150, 800)
        theta = (bearing - math.pi / 2 + math.pi) / (2 * math.pi)
    obs = observe(*env.pose, env.geometry)
    np.testing.assert_allclose(obs, [d, w, theta], atol=1e-12)
    assert env.observation_space.contains(obs)


def test_theta_is_symmetric_across_the_centre_line():
    g = CorridorEnv().geometry
    for heading_deg in range(0, 360, 15):
        phi = heading_deg * DEG
        left = observe(100.0, 500.0, phi, g)[2]
        right = observe(200.0, 500.0, math.pi - phi, g)[2]  # the mirror image
        assert left - 0.5 == pytest.approx(0.5 - right, abs=1e-12)


def test_step_returns_the_observation_of_the_new_pose():
    env = placed(100.0, 300.0, 0.3)
    obs, _, _, _, info = env.step(1)  # +60 degrees
    phi = 0.3 + 60 * DEG
    x, y = 100.0 + 10 * math.cos(phi), 300.0 + 10 * math.sin(phi)
    bearing = math.atan2(800 - y, 150 - x)
    theta = ((bearing - phi + math.pi) % (2 * math.pi)) / (2 * math.pi)
    np.testing.assert_allclose(obs, [(800 - y) / 800, x / 300, theta], atol=1e-12)


# -- Seeding --------------------------------------------------------------------------------------


def rollout(seed: int, actions) -> list[np.ndarray]:
    env = CorridorEnv()
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, _, terminated, truncated, _ = env.step(a)
        out.append(obs)
        if terminated or truncated:
            break
    return out


def test_same_seed_same_actions_identical_observations():
    actions = np.random.default_rng(0).integers(12, size=300).tolist()
    a, b = rollout(11, actions), rollout(11, actions)
    assert len(a) == len(b)
    for oa, ob in zip(a, b, strict=True):
        assert np.array_equal(oa, ob)


def test_different_seeds_give_different_start_headings():
    headings = set()
    for seed in range(20):
        _, info = CorridorEnv().reset(seed=seed)
        headings.add(info["pose"][2])
    assert len(headings) == 20


def test_start_headings_cover_the_circle():
    env = CorridorEnv()
    env.reset(seed=0)
    headings = np.array([env.reset()[1]["pose"][2] for _ in range(2000)])
    assert headings.min() >= 0.0 and headings.max() < 2 * math.pi
    counts, _ = np.histogram(headings, bins=4, range=(0, 2 * math.pi))
    assert counts.min() > 400  # 500 expected per quadrant


# -- Arguments ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name", "allowed"),
    [
        ({"width": 20.0}, "width", "> 2*robot_radius = 20.0"),
        ({"width": 15.0}, "width", "> 2*robot_radius = 20.0"),
        ({"width": 30.0, "robot_radius": 15.0}, "width", "> 2*robot_radius = 30.0"),
        ({"speed": 0.0}, "speed", "> 0"),
        ({"speed": -1.0}, "speed", "> 0"),
        ({"reward_depth": 800.0}, "reward_depth", "(0, length=800.0)"),
        ({"reward_depth": 900.0}, "reward_depth", "(0, length=800.0)"),
        ({"reward_depth": 0.0}, "reward_depth", "(0, length=800.0)"),
        ({"n_actions": 1}, "n_actions", ">= 2"),
        ({"n_actions": 0}, "n_actions", ">= 2"),
        ({"n_actions": 2.5}, "n_actions", "integer >= 2"),
        ({"start_x": 5.0}, "start_x", "[10.0, 290.0]"),
        ({"start_x": 295.0}, "start_x", "[10.0, 290.0]"),
        ({"start_y": 5.0}, "start_y", "[10.0, 750.0)"),
        ({"start_y": 760.0}, "start_y", "[10.0, 750.0)"),
        ({"robot_radius": 0.0}, "robot_radius", "> 0"),
        ({"length": float("nan")}, "length", "finite"),
        ({"max_steps": 0}, "max_steps", ">= 1"),
    ],
)
def test_bad_arguments_are_rejected(kwargs, name, allowed):
    with pytest.raises(ValueError) as err:
        CorridorEnv(**kwargs)
    message = str(err.value)
    assert message.startswith(f"{name}="), message
    assert allowed in message, message


def test_bad_arguments_through_make():
    with pytest.raises(ValueError, match="speed"):
        gym.make("corridor_rl/Corridor-v0", speed=0.0)


# -- is_blocked and move --------------------------------------------------------------------------


def test_is_blocked_agrees_with_move_and_hand_geometry():
    g = CorridorEnv().geometry
    rng = np.random.default_rng(1)
    for _ in range(500):
        # poses near the walls, where blocking happens
        x = float(rng.choice([rng.uniform(10, 25), rng.uniform(275, 290), rng.uniform(10, 290)]))
        y = float(rng.choice([rng.uniform(10, 25), rng.uniform(10, 745)]))
        heading = float(rng.uniform(0, 2 * math.pi))
        mask = blocked_actions(x, y, heading, g)
        assert mask.shape == (12,) and mask.dtype == bool
        for a in range(12):
            phi = heading + (a + 1) * 2 * math.pi / 12
            nx, ny = x + 10 * math.cos(phi), y + 10 * math.sin(phi)
            margin = min(abs(nx - 10), abs(nx - 290), abs(ny - 10))
            if margin < 1e-9:
                continue  # on a wall to rounding: either answer is defensible
            expected = nx < 10 or nx > 290 or ny < 10
            mx, my, mphi, bumped = move(x, y, heading, a, g)
            assert is_blocked(x, y, heading, a, g) == bumped == expected == mask[a]
            assert angle_diff(mphi, phi) < 1e-12
            if bumped:
                assert (mx, my) == (x, y)
            else:
                assert (mx, my) == pytest.approx((nx, ny), abs=1e-9)


def test_blocked_actions_by_hand_next_to_the_left_wall():
    # At x = 12 facing +y, a move is blocked when x + 10cos(phi') < 10, i.e. cos(phi') < -0.2:
    # phi' = 90 + 30(i+1) degrees is blocked for 120 < phi' < 240 (cos 120 = -0.5 < -0.2, ...),
    # i.e. phi' in {120, 150, 180, 210, 240} -> actions 0..4; 270 (action 5) leaves y = 400 - 10.
    mask = blocked_actions(12.0, 400.0, math.pi / 2, CorridorEnv().geometry)
    assert np.flatnonzero(mask).tolist() == [0, 1, 2, 3, 4]
