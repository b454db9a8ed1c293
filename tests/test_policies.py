"""The action module (docs/design.md §2): supplied control, greedy choice and bump avoidance."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from corridor_rl.sim.actions import (
    avoid_bump,
    epsilon_greedy_action,
    greedy_action,
    supplied_action,
)
from corridor_rl.sim.env import CorridorEnv, blocked_actions, is_blocked

DEG = math.pi / 180.0
N_DRAWS = 6000


def assert_uniform(counts: Counter, support, n: int) -> None:
    """Every value of `support` drawn, nothing else, each within 5 standard deviations."""
    assert set(counts) == set(support), (sorted(counts), sorted(support))
    p = 1.0 / len(support)
    sd = math.sqrt(n * p * (1 - p))
    for value in support:
        assert abs(counts[value] - n * p) < 5 * sd, (value, counts[value], n * p)


def forward_by_hand(heading_deg: float, n_actions: int = 12) -> list[int]:
    """Actions whose new heading lies strictly between 0 and 180 degrees, in exact degrees."""
    out = []
    for a in range(n_actions):
        new = (heading_deg + (a + 1) * 360 / n_actions) % 360
        if 0 < new < 180:
            out.append(a)
    return out


# -- supplied control -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("heading_deg", "expected"),
    [
        # From 0 degrees the new headings are 30, 60, ..., 360: forward are 30..150 (actions 0-4);
        # 180 (action 5) and 360 (action 11) point along the wall and have no forward component.
        (0.0, [0, 1, 2, 3, 4]),
        # From 90: 120, 150 (actions 0, 1) and 390=30, 420=60, 450=90 (actions 9, 10, 11).
        (90.0, [0, 1, 9, 10, 11]),
        # From 180: 210..360 are backward, 390=30..510=150 are actions 6..10.
        (180.0, [6, 7, 8, 9, 10]),
        # From 10: 40..160 (actions 0-4) and 370=10 (action 11).
        (10.0, [0, 1, 2, 3, 4, 11]),
    ],
)
def test_supplied_action_picks_forward_actions_uniformly(heading_deg, expected):
    assert forward_by_hand(heading_deg) == expected
    rng = np.random.default_rng(0)
    g = CorridorEnv().geometry
    draws = [supplied_action(heading_deg * DEG, g, rng) for _ in range(N_DRAWS)]
    assert_uniform(Counter(draws), expected, N_DRAWS)


def test_supplied_action_is_always_forward_from_random_headings():
    g = CorridorEnv().geometry
    rng = np.random.default_rng(1)
    for _ in range(2000):
        heading = float(rng.uniform(0, 2 * math.pi))
        a = supplied_action(heading, g, rng)
        assert math.sin(heading + (a + 1) * 2 * math.pi / 12) > 0


def test_supplied_action_with_eight_actions():
    g = CorridorEnv().geometry._replace(n_actions=8)
    rng = np.random.default_rng(2)
    heading_deg = 20.0
    expected = forward_by_hand(heading_deg, 8)  # 65, 110, 155, 380=20 -> actions 0, 1, 2, 7
    assert expected == [0, 1, 2, 7]
    draws = [supplied_action(heading_deg * DEG, g, rng) for _ in range(N_DRAWS)]
    assert_uniform(Counter(draws), expected, N_DRAWS)


# -- greedy and epsilon-greedy --------------------------------------------------------------------


def test_greedy_action_single_best():
    rng = np.random.default_rng(0)
    q = np.array([0.1, -2.0, 0.7, 0.69999])
    assert {greedy_action(q, rng) for _ in range(50)} == {2}


def test_greedy_action_breaks_ties_uniformly():
    rng = np.random.default_rng(3)
    q = np.array([1.0, 3.0, 3.0, 0.0, 3.0, 2.9999999, 3.0])
    draws = [greedy_action(q, rng) for _ in range(N_DRAWS)]
    assert_uniform(Counter(draws), [1, 2, 4, 6], N_DRAWS)


def test_greedy_action_all_equal_is_uniform_over_all():
    rng = np.random.default_rng(4)
    q = np.zeros(12)
    draws = [greedy_action(q, rng) for _ in range(N_DRAWS)]
    assert_uniform(Counter(draws), range(12), N_DRAWS)


def test_epsilon_greedy_extremes_and_rate():
    rng = np.random.default_rng(5)
    q = np.arange(12.0)
    assert {epsilon_greedy_action(q, 0.0, rng) for _ in range(200)} == {11}
    assert_uniform(
        Counter(epsilon_greedy_action(q, 1.0, rng) for _ in range(N_DRAWS)), range(12), N_DRAWS
    )
    # epsilon = 0.1: the best action with probability 0.9 + 0.1/12
    n = 20000
    hits = sum(epsilon_greedy_action(q, 0.1, rng) == 11 for _ in range(n))
    p = 0.9 + 0.1 / 12
    assert abs(hits - n * p) < 5 * math.sqrt(n * p * (1 - p))


# -- bump avoidance -------------------------------------------------------------------------------


def test_avoid_bump_next_to_the_left_wall():
    # At x = 12 facing +y, actions 0-4 are blocked (see test_env); the other seven are free.
    g = CorridorEnv().geometry
    pose = (12.0, 400.0, math.pi / 2)
    blocked = [0, 1, 2, 3, 4]
    free = [a for a in range(12) if a not in blocked]
    assert np.flatnonzero(blocked_actions(*pose, g)).tolist() == blocked
    rng = np.random.default_rng(6)
    for a in free:
        assert {avoid_bump(a, pose, g, rng) for _ in range(50)} == {a}
    for a in blocked:
        draws = [avoid_bump(a, pose, g, rng) for _ in range(3500)]
        assert_uniform(Counter(draws), free, 3500)


def test_avoid_bump_never_returns_a_blocked_action_when_a_free_one_exists():
    g = CorridorEnv().geometry
    rng = np.random.default_rng(7)
    for _ in range(400):
        pose = (
            float(rng.uniform(10, 30)),
            float(rng.uniform(10, 30)),
            float(rng.uniform(0, 2 * math.pi)),
        )
        mask = blocked_actions(*pose, g)
        assert not mask.all()  # in the default corridor some move is always possible
        for a in range(12):
            b = avoid_bump(a, pose, g, rng)
            assert not is_blocked(*pose, b, g)
            if not mask[a]:
                assert b == a


def test_avoid_bump_keeps_the_action_when_every_move_is_blocked():
    # A corridor one pixel wider than the robot, against the start wall: every heading either
    # leaves by more than half a pixel sideways or goes backwards, so nothing can move.
    g = CorridorEnv().geometry._replace(width=21.0, robot_radius=10.0, speed=10.0)
    pose = (10.5, 10.0, 0.1)
    assert blocked_actions(*pose, g).all()
    rng = np.random.default_rng(8)
    for a in range(12):
        assert avoid_bump(a, pose, g, rng) == a
