"""Obstacles (docs/design.md §6.3): blocking, validation and the optimum, against hand geometry,
a fine grid search and random walks."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

import corridor_rl  # noqa: F401  (registers corridor_rl/Corridor-v0)
from corridor_rl.common.checks import ConfigError
from corridor_rl.kernels import hits_obstacle as hits_obstacle_jit
from corridor_rl.learn.teachers import Scripted, scripted_action, waypoint
from corridor_rl.sim.actions import avoid_bump, supplied_action
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv, blocked_actions, move, optimal_steps
from corridor_rl.sim.obstacles import as_array, hits_obstacle, optimum

PILLAR = [[150.0, 400.0, 50.0]]
SLALOM = [[60.0, 300.0, 100.0], [240.0, 550.0, 100.0]]
STRAIGHT = 11  # the 360° turn of 12 actions: keep the heading


def placed(x: float, y: float, heading: float, obstacles) -> CorridorEnv:
    env = CorridorEnv(obstacles=obstacles)
    env.reset(seed=0)
    env.pose = (x, y, heading)
    return env


def path_length(env: CorridorEnv) -> float:
    g = env.geometry
    return optimum(
        g.width, g.length, g.robot_radius, g.reward_depth, g.obstacles, env.start_x, env.start_y
    ).length


# -- blocking -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("start", "heading", "blocked"),
    [
        # head-on up the middle: p' = (150, 340) is exactly r + R = 60 from the centre: allowed
        ((150.0, 330.0), math.pi / 2, False),
        # one pixel further on, p' = (150, 341) is 59 from it: blocked
        ((150.0, 331.0), math.pi / 2, True),
        # along the tangent y = 340, p' = (150, 340) grazes the grown disc: allowed
        ((140.0, 340.0), 0.0, False),
        # half a pixel inside the tangent: blocked
        ((140.0, 340.5), 0.0, True),
        # a 3-4-5 triangle: p' = (186, 448), exactly 60 from the centre: allowed
        ((176.0, 448.0), 0.0, False),
        # p' = (185.9, 448): sqrt(35.9² + 48²) = 59.94 < 60: blocked
        ((175.9, 448.0), 0.0, True),
        # p' = (211, 400): 61 from the centre, beside the pillar: allowed
        ((211.0, 390.0), math.pi / 2, False),
    ],
)
def test_blocking_at_a_pillar_matches_hand_geometry(start, heading, blocked):
    env = placed(*start, heading, PILLAR)
    _, _, _, _, info = env.step(STRAIGHT)
    assert info["bumped"] is blocked
    if blocked:
        assert info["pose"][:2] == start  # it turned (by 360°) but did not move
    else:
        assert info["pose"][:2] != start


def test_a_tangent_pass_is_never_blocked():
    """Driving along y = 340, the tangent of the grown pillar, touches it at x = 150 only."""
    env = placed(100.0, 340.0, 0.0, PILLAR)
    for _ in range(10):
        _, _, _, _, info = env.step(STRAIGHT)
        assert not info["bumped"]
    assert info["pose"][:2] == pytest.approx((200.0, 340.0))


def test_a_buttress_blocks_inside_its_wall_too():
    g = CorridorEnv().geometry._replace(obstacles=as_array(SLALOM))
    # (15, 300) is 45 from the centre (60, 300): inside the disc that reaches into the left wall
    assert move(25.0, 300.0, math.pi, STRAIGHT, g)[3]
    # (171, 300) is 111 > 110 from it: beside the buttress, free
    assert not move(161.0, 300.0, 0.0, STRAIGHT, g)[3]


def test_blocked_actions_mark_exactly_the_moves_into_the_pillar():
    g = CorridorEnv().geometry._replace(obstacles=as_array(PILLAR))
    x, y, heading = 150.0, 335.0, 0.0
    mask = blocked_actions(x, y, heading, g)
    for a in range(12):
        phi = (a + 1) * 2 * math.pi / 12
        nx, ny = x + 10 * math.cos(phi), y + 10 * math.sin(phi)
        assert mask[a] == (math.hypot(nx - 150, ny - 400) < 60), a
    assert mask.any() and not mask.all()


def test_the_compiled_blocking_test_equals_the_python_one():
    rng = np.random.default_rng(5)
    discs = np.array([[150.0, 400.0, 50.0], [60.0, 300.0, 100.0], [240.0, 550.0, 10.0]])
    as_tuples = tuple(map(tuple, discs))
    points = rng.uniform([0, 0], [300, 800], size=(3000, 2))
    # and points exactly at r + R (3-4-5 triangles round the first disc): not blocked
    points = np.vstack([points, [[186.0, 448.0], [114.0, 352.0], [150.0, 340.0]]])
    for x, y in points:
        expected = hits_obstacle(x, y, 10.0, as_tuples)
        assert hits_obstacle_jit(x, y, 10.0, discs) == expected
        assert expected == any(math.hypot(x - cx, y - cy) < 10 + r for cx, cy, r in discs)
    assert not hits_obstacle_jit(150.0, 400.0, 10.0, as_array([]))
    assert not hits_obstacle(150.0, 400.0, 10.0, ())


def test_supplied_control_treats_an_obstacle_as_a_wall():
    g = CorridorEnv().geometry._replace(obstacles=as_array(PILLAR))
    pose = (150.0, 335.0, math.pi / 2)  # facing the pillar, 5 px short of touching it
    rng = np.random.default_rng(0)
    free = ~blocked_actions(*pose, g)
    chosen = set()
    for _ in range(300):
        action = avoid_bump(supplied_action(pose[2], g, rng), pose, g, rng)
        assert free[action]
        chosen.add(action)
    assert STRAIGHT not in chosen and len(chosen) > 3


# -- validation ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("obstacles", "key", "allowed"),
    [
        ([[150, 400, 5]], "env.obstacles[0]", "radius must be >= env.speed = 10"),
        ([[350, 400, 50]], "env.obstacles[0]", "centre must lie inside the corridor"),
        ([[150, -1, 50]], "env.obstacles[0]", "centre must lie inside the corridor"),
        ([[150, 400, 50], [150, 60, 15]], "env.obstacles[1]", "overlaps the start disc"),
        ([[150, 710, 50]], "env.obstacles[0]", "reaches into the reward area"),
        ([[150, 400, 131]], "env.obstacles", "closes the corridor"),
        ([[70, 300, 71], [230, 300, 71]], "env.obstacles", "closes the corridor"),
        ([[150, 400]], "env.obstacles[0]", "three finite numbers"),
        ([[150, 400, "a"]], "env.obstacles[0]", "three finite numbers"),
        ([7], "env.obstacles[0]", "three finite numbers"),
        ([[150, 400, math.inf]], "env.obstacles[0]", "three finite numbers"),
    ],
)
def test_unusable_obstacles_are_refused_naming_the_key(obstacles, key, allowed):
    with pytest.raises(ConfigError) as info:
        EnvConfig(obstacles=obstacles)
    message = str(info.value)
    assert message.startswith(key + "=") and allowed in message
    assert "\n" not in message


@pytest.mark.parametrize(
    "obstacles",
    [
        [[150, 400, 130]],  # grown by r: a gap of exactly 0 for the centre at x = 10 and x = 290
        [[70, 300, 70], [230, 300, 70]],  # grown discs touch at (150, 300): one point gets through
        [[150, 60, 10]],  # touching the start disc: allowed
        [[150, 700, 50]],  # touching the reward area: allowed
        [[0, 400, 50], [300, 500, 50]],  # centres on the walls
    ],
)
def test_obstacles_at_the_limits_are_accepted(obstacles):
    env = CorridorEnv.from_config(EnvConfig(obstacles=obstacles))
    assert math.isfinite(path_length(env))


def test_a_gap_of_exactly_the_robots_width_is_the_only_way_through():
    """The grown discs touch at (150, 300); both walls are closed. The straight line goes
    through that point, and so does the robot, driving straight up."""
    env = CorridorEnv(obstacles=[[70, 300, 70], [230, 300, 70]])
    assert path_length(env) == pytest.approx(710.0)
    env.reset(seed=0)
    env.pose = (150.0, 40.0, math.pi / 2)
    poses = []
    for _ in range(71):
        _, _, terminated, _, info = env.step(STRAIGHT)
        assert not info["bumped"]
        poses.append(info["pose"][:2])
    assert terminated and (150.0, 300.0) in poses
    with pytest.raises(ConfigError, match="closes the corridor"):  # closed by 1/1000 px
        CorridorEnv(obstacles=[[70, 300, 70.001], [230, 300, 70]])


# -- the optimum --------------------------------------------------------------------------------


def right_and_left_routes(cx: float, cy: float, rho: float, sx=150.0, sy=40.0, goal_y=750.0):
    """Hand geometry for one disc in the way: tangent from the start, arc to the disc's
    rightmost (or leftmost) point, then straight up."""
    d = math.hypot(sx - cx, sy - cy)
    tangent = math.sqrt(d * d - rho * rho)
    towards_start = math.atan2(sy - cy, sx - cx)
    touch_right = towards_start + math.acos(rho / d)  # counterclockwise from the start's side
    touch_left = towards_start - math.acos(rho / d)
    right = tangent + rho * (0.0 - touch_right) + (goal_y - cy)
    left = tangent + rho * (touch_left - (-math.pi)) + (goal_y - cy)
    return right, left


def test_the_pillar_optimum_matches_hand_geometry():
    env = CorridorEnv(obstacles=PILLAR)
    expected = math.sqrt(360**2 - 60**2) + 60 * (math.pi / 2 - math.acos(1 / 6)) + 350
    assert right_and_left_routes(150, 400, 60) == pytest.approx((expected, expected))
    assert path_length(env) == pytest.approx(expected, rel=1e-12)  # 715.01 px
    assert optimal_steps(env.geometry, env.start_y, env.start_x) == 72


@pytest.mark.parametrize("cx", [120.0, 185.0])
def test_an_off_centre_pillar_is_passed_on_its_shorter_side(cx):
    env = CorridorEnv(obstacles=[[cx, 400.0, 50.0]])
    assert path_length(env) == pytest.approx(min(right_and_left_routes(cx, 400, 60)), rel=1e-12)


def test_without_obstacles_or_out_of_the_way_the_optimum_is_the_straight_line():
    assert optimal_steps(CorridorEnv().geometry, 40.0) == 71
    env = CorridorEnv(obstacles=[[30, 400, 15]])
    assert path_length(env) == pytest.approx(710.0)
    assert optimal_steps(env.geometry, 40.0, 150.0) == 71
    with pytest.raises(ValueError, match="start_x"):
        optimal_steps(env.geometry, 40.0)


def grid_shortest_path(env: CorridorEnv, spacing: float) -> float:
    """Dijkstra on a 16-connected grid of the free space, every edge checked exactly against
    every grown disc: a path the robot could drive, so never shorter than the optimum (save
    where the grid straddles a touching point, which neither test layout has)."""
    g = env.geometry
    r = g.robot_radius
    xs = np.arange(r, g.width - r + 1e-9, spacing)
    ys = np.arange(env.start_y, g.goal_y + 1e-9, spacing)  # the start and the goal line on it
    ys = np.concatenate([np.arange(env.start_y - spacing, r - 1e-9, -spacing)[::-1], ys])
    gx, gy = np.meshgrid(xs, ys)
    discs = np.array([(x, y, radius + r) for x, y, radius in g.obstacles])
    free = np.ones(gx.shape, dtype=bool)
    for cx, cy, rho in discs:
        free &= np.hypot(gx - cx, gy - cy) >= rho
    index = np.arange(gx.size).reshape(gx.shape)
    rows, cols, costs = [], [], []
    for di, dj in [(0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)]:
        i0, i1 = max(0, -di), gx.shape[0] - max(0, di)
        j0, j1 = max(0, -dj), gx.shape[1] - max(0, dj)
        a = index[i0:i1, j0:j1].ravel()
        b = index[i0 + di : i1 + di, j0 + dj : j1 + dj].ravel()
        ok = free.ravel()[a] & free.ravel()[b]
        a, b = a[ok], b[ok]
        ax_, ay_ = gx.ravel()[a], gy.ravel()[a]
        bx_, by_ = gx.ravel()[b], gy.ravel()[b]
        for cx, cy, rho in discs:  # exact distance from each centre to each edge
            dx, dy = bx_ - ax_, by_ - ay_
            t = np.clip(((cx - ax_) * dx + (cy - ay_) * dy) / (dx * dx + dy * dy), 0, 1)
            clear = np.hypot(ax_ + t * dx - cx, ay_ + t * dy - cy) >= rho
            a, b, ax_, ay_, bx_, by_ = (v[clear] for v in (a, b, ax_, ay_, bx_, by_))
        rows.append(a)
        cols.append(b)
        costs.append(np.hypot(bx_ - ax_, by_ - ay_))
    graph = coo_matrix(
        (np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))),
        shape=(gx.size, gx.size),
    ).tocsr()
    start = index[np.argmin(np.abs(ys - env.start_y)), np.argmin(np.abs(xs - env.start_x))]
    assert (gx.ravel()[start], gy.ravel()[start]) == (env.start_x, env.start_y)
    dist = dijkstra(graph, directed=False, indices=start)
    return float(dist.reshape(gx.shape)[-1].min())  # the last row is the goal line


def slalom_by_hand() -> float:
    """Start, tangent to the first buttress's right side, round it counterclockwise, across on
    the inner common tangent to the second one's left side, round it clockwise to its leftmost
    point (130, 550), then straight up to y = 750."""
    rho, (c1x, c1y), (c2x, c2y) = 110.0, (60.0, 300.0), (240.0, 550.0)
    d = math.hypot(150 - c1x, 40 - c1y)
    first_touch = math.atan2(40 - c1y, 150 - c1x) + math.acos(rho / d)
    apart = math.hypot(c2x - c1x, c2y - c1y)
    leave = math.atan2(c2y - c1y, c2x - c1x) - math.acos(2 * rho / apart)  # inner tangent
    return (
        math.sqrt(d * d - rho * rho)
        + rho * (leave - first_touch)
        + math.sqrt(apart**2 - (2 * rho) ** 2)
        + rho * ((leave + math.pi) - math.pi)  # on the second disc: from leave + π back to π
        + (750.0 - c2y)
    )


def test_the_slalom_optimum_matches_hand_geometry_and_a_fine_grid_search():
    env = CorridorEnv(obstacles=SLALOM)
    exact = path_length(env)
    assert exact == pytest.approx(slalom_by_hand(), rel=1e-12)  # 714.12 px
    grid = grid_shortest_path(env, spacing=1.0)
    # 16 grid directions are at most 26.6° apart: a grid path is up to 1/cos(13.3°) = 2.75%
    # longer than the straight segments it stands for (here 1.4%)
    assert exact <= grid <= exact * 1.0275, (exact, grid)
    assert optimal_steps(env.geometry, env.start_y, env.start_x) == math.ceil(exact / 10) == 72


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_layouts_agree_with_a_grid_search(seed):
    rng = np.random.default_rng(seed)
    while True:  # a few random discs the corridor accepts, some touching walls or each other
        discs = [
            [float(rng.uniform(0, 300)), float(rng.uniform(100, 650)), float(rng.uniform(10, 60))]
            for _ in range(4)
        ]
        try:
            env = CorridorEnv(obstacles=discs)
        except ConfigError:
            continue
        break
    exact = path_length(env)
    grid = grid_shortest_path(env, spacing=2.0)
    assert exact <= grid * (1 + 1e-9) and grid <= exact * 1.0275, (discs, exact, grid)


@pytest.mark.parametrize("obstacles", [PILLAR, SLALOM])
def test_the_drawn_optimum_is_collision_free_and_as_long_as_reported(obstacles):
    env = CorridorEnv(obstacles=obstacles)
    g = env.geometry
    path = optimum(g.width, g.length, g.robot_radius, g.reward_depth, g.obstacles, 150, 40)
    points = np.array(path.points)
    assert tuple(points[0]) == (150.0, 40.0) and points[-1, 1] == pytest.approx(750.0)
    fine = np.concatenate(
        [
            np.linspace(a, b, 50, endpoint=False)
            for a, b in zip(points[:-1], points[1:], strict=True)
        ]
    )
    for cx, cy, radius in obstacles:  # a 2° chord dips rho·(1 - cos 1°) into its disc
        sag = (radius + 10) * (1 - math.cos(math.radians(1)))
        assert np.hypot(fine[:, 0] - cx, fine[:, 1] - cy).min() >= radius + 10 - sag - 1e-9
    assert np.all((fine[:, 0] >= 10 - 1e-9) & (fine[:, 0] <= 290 + 1e-9))
    chords = np.hypot(*np.diff(points, axis=0).T).sum()  # arcs drawn as 2° chords: a bit shorter
    assert path.length * (1 - 1e-3) <= chords <= path.length * (1 + 1e-12)


# -- Gymnasium ----------------------------------------------------------------------------------


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("obstacles", [PILLAR, SLALOM])
def test_make_with_obstacles_passes_check_env(obstacles):
    env = gym.make("corridor_rl/Corridor-v0", obstacles=obstacles)
    assert env.unwrapped.geometry.obstacles.tolist() == obstacles
    check_env(env.unwrapped)


# -- the invariant: no pose ever overlaps an obstacle --------------------------------------------

layouts = st.sampled_from([PILLAR, SLALOM, [[100, 250, 40], [200, 420, 60], [40, 600, 30]]])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    obstacles=layouts,
    seed=st.integers(0, 2**32 - 1),
    actions=st.lists(st.integers(0, 11), min_size=50, max_size=400),
)
def test_random_walks_never_enter_an_obstacle(obstacles, seed, actions):
    env = CorridorEnv(obstacles=obstacles)
    env.reset(seed=seed)
    for action in actions:
        x, y, heading = env.pose
        phi = (heading + (action + 1) * 2 * math.pi / 12) % (2 * math.pi)
        nx, ny = x + 10 * math.cos(phi), y + 10 * math.sin(phi)
        would_hit = any(math.hypot(nx - cx, ny - cy) < 10 + r for cx, cy, r in obstacles)
        would_hit |= nx < 10 or nx > 290 or ny < 10
        _, _, terminated, _, info = env.step(action)
        assert info["bumped"] == would_hit
        px, py, _ = info["pose"]
        for cx, cy, r in obstacles:
            assert math.hypot(px - cx, py - cy) >= 10 + r
        if terminated:
            break


# -- the scripted teacher steers round obstacles ------------------------------------------------


def test_the_scripted_waypoint_is_the_tangent_point_of_the_pillar():
    g = CorridorEnv().geometry._replace(obstacles=as_array(PILLAR))
    # From (150, 40) the tangents to the pillar grown to 60 touch it at 390, 10·sqrt(35) aside.
    x, y = waypoint(150.0, 40.0, g)
    assert abs(x - 150.0) == pytest.approx(10 * math.sqrt(35), abs=1e-9)
    assert y == pytest.approx(390.0, abs=1e-9)
    # beside the pillar, the way is straight up the free side
    assert waypoint(230.0, 500.0, g) == pytest.approx((230.0, 750.0))


@pytest.mark.parametrize("obstacles", [PILLAR, SLALOM], ids=["pillar", "slalom"])
def test_the_scripted_controller_reaches_the_goal_round_obstacles(obstacles):
    env = CorridorEnv(obstacles=obstacles)
    optimum_steps = optimal_steps(env.geometry, env.start_y, env.start_x)
    teacher = Scripted()
    for seed in range(5):
        rng = np.random.default_rng(seed)
        env.reset(seed=seed)
        while True:
            _, _, terminated, truncated, info = env.step(
                teacher.action(env.pose, env.geometry, rng)
            )
            x, y, _ = info["pose"]
            assert not hits_obstacle(x, y, 10.0, obstacles)
            if terminated or truncated:
                break
        assert terminated, seed
        assert info["steps"] <= 1.25 * optimum_steps, (
            seed,
            info["steps"],
        )  # measured 73-87 against 72


def test_heading_for_the_far_end_would_hit_the_pillar():
    """Why the waypoint: the goal-bearing controller of an empty corridor walks into it."""
    g = CorridorEnv().geometry._replace(obstacles=as_array(PILLAR))
    x, y, heading = 150.0, 40.0, math.pi / 2
    empty = CorridorEnv().geometry
    for _ in range(40):
        x, y, heading, bumped = move(x, y, heading, scripted_action((x, y, heading), empty), g)
        if bumped:
            break
    assert bumped and y == pytest.approx(340.0)
