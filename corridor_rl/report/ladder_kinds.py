"""What the value ladder (docs/design.md §7) needs of each HEDGER kind: the exact values at its
stored points, its own greedy choice, and its stored transitions for Rung 2.

A kind's stored point fixes the move it was learned from: (d, w, θ, a) a pose and an action
(index, or u = 2a − 1 with real actions), (d, w, θ′, 0) a position and the heading after the turn
(directions, §6.5). Moves are deterministic, so the simulator gives each point's Q*_ideal and
its s', reward and terminal flag. An afterstate point (d, w, 0, 0) is only where a transition
started (§6.4): its exact value is V*_ideal there, and its lookahead needs the episode's lattice
of headings, which the run's consecutive points give (every heading of an episode is the start
heading plus whole turns of 2π/n, and an unblocked step of v px shows one of them).

The greedy choices go through the learner's own interface (Hedger.q_values, action_values with
the task passed in, best_action), so each rung is chosen by the kind's own Algorithm 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from corridor_rl import kernels
from corridor_rl.common.signals import held
from corridor_rl.learn.agent import Agent
from corridor_rl.learn.registry import hedger_model
from corridor_rl.report.ideal import IdealValue, pose_of
from corridor_rl.sim.actions import greedy_action, random_u
from corridor_rl.sim.env import observe

STEP_TOL = 1e-6  # px and rad: consecutive afterstate points one unblocked step (v px) apart


class LadderError(ValueError):
    """A run the ladder cannot climb, in one line naming it and why."""


class Greedy(Agent):
    """A learner's greedy choice (before noise and bump avoidance), as the evaluation loop asks
    for it; `choose(obs, pose, rng)` is the kind's."""

    def __init__(self, choose):
        super().__init__()
        self.choose = choose

    def greedy(self, obs, pose, geometry, rng):
        return self.choose(obs, pose, rng)


class Kind:
    """Q over (s, a) with discrete actions, docs/design.md §3: the base the other kinds vary."""

    name = "Q over (d, w, θ, a)"
    fitted = "fitted Q iteration"  # Rung 2's name

    def moves(self, points, geometry) -> list[tuple]:
        """The move each stored point was learned from, as kernels.move returns it."""
        n = geometry.n_actions
        return [kernels.move(*pose_of(x, geometry), int(round(x[3] * n)) - 1, geometry)
                for x in points]  # fmt: skip

    def exact(self, ideal: IdealValue, points) -> np.ndarray:
        """Rung 1's values: Q*_ideal at every stored point."""
        return np.array([ideal.of_move(m) for m in self.moves(points, ideal.geometry)])

    def greedy(self, agent, task) -> Agent:
        return Greedy(lambda obs, pose, rng: greedy_action(agent.q_values(obs), rng))

    def transitions(self, agent, ideal: IdealValue, run_dir: Path):
        """(s', reward, terminal) of every stored transition, re-run through the simulator."""
        g = ideal.geometry
        moves = self.moves(agent.points, g)
        states = np.array([observe(x, y, h, g) for x, y, h, _ in moves]).reshape(-1, 3)
        terminal = np.array([not b and y >= g.goal_y for _, y, _, b in moves], dtype=bool)
        rewards = np.where(terminal, ideal.goal_reward, 0.0)
        return states, rewards, terminal

    def backups(self, agent, data, gamma: float, task) -> np.ndarray:
        """One sweep of Rung 2: every stored point's target from the current values."""
        with held():
            return kernels.backups(agent.model, *data, float(gamma))

    def sweeps(self, agent, data, gamma: float, task):
        """Rung 2's sweep as a function of nothing: its targets from the agent's current
        values. Over (s, a) the sweeps share a plan (kernels.fqi_plan: the same targets, bit
        for bit), unless the set is too large to keep one; other kinds call `backups` each
        time."""
        gamma = float(gamma)
        if type(self).backups is Kind.backups:
            states, rewards, terminal = data
            model = agent.model
            with held():
                total = kernels.fqi_candidate_count(model, states, terminal)
                if total <= kernels.FQI_MAX_CANDIDATES:
                    plan = kernels.fqi_plan(model, states, terminal, total)

                    def planned():
                        with held():
                            return kernels.fqi_sweep(model, plan, states, rewards, terminal, gamma)

                    return planned
        return lambda: self.backups(agent, data, gamma, task)


class Directions(Kind):
    """Q over (d, w, θ′), θ′ the angle to the target after the turn (§6.5)."""

    name = "Q over (d, w, θ′)"

    def moves(self, points, geometry):
        # θ′ in place of θ gives the pose after the turn; the move goes straight on from there.
        return [kernels.advance(*pose_of(x, geometry), geometry) for x in points]

    def backups(self, agent, data, gamma, task):
        with held():
            return kernels.backups_directions(
                agent.model, *data, float(gamma), task.geometry.n_actions
            )


class RealActions(Kind):
    """Q over (d, w, θ, a) with a = (u + 1)/2, u a real action in [−1, 1] (§6.1)."""

    name = "Q over (d, w, θ, a), real u"

    def moves(self, points, geometry):
        return [kernels.move_u(*pose_of(x, geometry), 2.0 * x[3] - 1.0, geometry) for x in points]

    def greedy(self, agent, task):
        def choose(obs, pose, rng):  # the maximiser's u; none `ok`: a uniform u, as greedy_u
            best = agent.best_action(obs)
            return float(best.u) if best.reason == kernels.OK else random_u(rng)

        return Greedy(choose)

    def backups(self, agent, data, gamma, task):
        with held():
            return kernels.backups_u(agent.model, *data, float(gamma))


class Afterstates(Kind):
    """V over (d, w) of the position after the move, chosen by one-step lookahead (§6.4).
    Rung 2 is fitted value iteration with the known moves: every stored V becomes
    max_a [r(s, a) + γ·V̂(p'(s, a))], Algorithm 2's own target, from the point's position and
    its episode's heading lattice."""

    name = "V over (d, w), lookahead"
    fitted = "fitted V iteration"

    def exact(self, ideal, points):
        g = ideal.geometry
        return np.array([ideal.of_position(g.width * w, g.length * (1.0 - d))
                         for d, w in np.asarray(points)[:, :2]])  # fmt: skip

    def greedy(self, agent, task):
        return Greedy(lambda obs, pose, rng: greedy_action(agent.action_values(pose, task)[0], rng))

    def transitions(self, agent, ideal, run_dir):
        """The pose of every stored point: its position, and a heading on its episode's lattice
        (all the lookahead needs: the n moves from any heading of the lattice are the same)."""
        ends = episode_ends(Path(run_dir), agent.n)
        try:
            return lattice_poses(agent.points, ends, ideal.geometry)
        except LadderError as ex:
            raise LadderError(f"{run_dir}: Rung 2 needs the points' headings: {ex}") from None

    def backups(self, agent, data, gamma, task):
        with held():
            return kernels.backups_v(agent.model, data, task)


class RealAfterstates(Afterstates):
    """V over (d, w) with real actions, chosen by the maximiser of r + γ·V̂(p'(s, u)) over u
    (§6.6). Rung 0 is the real-action planner (the lookahead on V*_ideal is Q*_ideal over u);
    Rung 2 backs every stored V up by that maximiser from the point's position. A point's
    heading is not stored, and none is needed: the turns u ∈ [−1, 1] reach every heading from
    any pose, so heading 0 is taken (it only places the maximiser's lattice)."""

    name = "V over (d, w), lookahead over real u"

    def greedy(self, agent, task):
        def choose(obs, pose, rng):  # the maximiser's u; none `ok`: a uniform u, as greedy_v_u
            u, _, ok = agent.best_move(pose, task)
            return u if ok else random_u(rng)

        return Greedy(choose)

    def transitions(self, agent, ideal, run_dir):
        g, points = ideal.geometry, np.asarray(agent.points)
        x, y = g.width * points[:, 1], g.length * (1.0 - points[:, 0])
        return np.column_stack((x, y, np.zeros(len(points))))

    def backups(self, agent, data, gamma, task):
        with held():
            return kernels.backups_v_u(agent.model, data, task)


ACTIONS, DIRECTIONS, REAL_ACTIONS = Kind(), Directions(), RealActions()
AFTERSTATES, REAL_AFTERSTATES = Afterstates(), RealAfterstates()


KINDS = {
    "turn": ACTIONS,
    "direction": DIRECTIONS,
    "real": REAL_ACTIONS,
    "afterstate": AFTERSTATES,
    "afterstate_real": REAL_AFTERSTATES,
}


def kind_of(agent) -> Kind:
    """The ladder's rungs for a HEDGER learner, by its value model (learn/values.py)."""
    model = agent.value_model
    if model.key not in KINDS:
        raise LadderError(f"{model.label()} has no ladder yet")
    return KINDS[model.key]


def refusal(cfg) -> str | None:
    """Why the ladder cannot climb a run of this config, or None when it can: the value model
    says whether it has a ladder (`ValueModel.ladder`)."""
    if cfg.agent.name != "hedger":
        return f"agent.name={cfg.agent.name}: the ladder stands on HEDGER's training set"
    model = hedger_model(cfg.agent, cfg.env)
    return None if model.ladder and model.key in KINDS else f"{model.label()} has no ladder yet"


# -- the heading lattice of afterstate points ----------------------------------------------------
def episode_ends(run_dir: Path, n_points: int) -> np.ndarray:
    """Where each training round's points end in the set, from train.csv's training_points."""
    path = run_dir / "train.csv"
    try:
        ends = pd.read_csv(path)["training_points"].to_numpy(dtype=np.int64)
    except (OSError, KeyError, ValueError) as ex:
        raise LadderError(f"{path}: no training_points per round ({ex})") from None
    if len(ends) == 0 or ends[-1] != n_points or np.any(np.diff(ends) < 0):
        raise LadderError(
            f"{path}: training_points end at {ends[-1] if len(ends) else 'nothing'}, "
            f"the agent file holds {n_points} points"
        )
    return ends


def lattice_poses(points, ends, geometry) -> np.ndarray:
    """(x, y, heading) of each afterstate point (d, w, 0, 0): the heading is the lattice offset
    of its episode, in [0, 2π/n), read off the episode's unblocked steps (v px each; a blocked
    step stays put). Refuses an episode whose points are not one lattice's path."""
    points = np.asarray(points)
    xy = np.column_stack((geometry.width * points[:, 1], geometry.length * (1.0 - points[:, 0])))
    spacing = kernels.TWO_PI / geometry.n_actions
    poses = np.column_stack((xy, np.zeros(len(xy))))
    start = 0
    for round_index, end in enumerate(ends, start=1):
        if end - start < 1:
            continue
        step = np.diff(xy[start:end], axis=0)
        length = np.hypot(step[:, 0], step[:, 1])
        moved = length > 0.0
        if not np.all(np.abs(length[moved] - geometry.speed) <= STEP_TOL):
            raise LadderError(f"round {round_index}: consecutive points are not single steps")
        if not moved.any():
            raise LadderError(f"round {round_index}: no unblocked step shows its headings")
        angles = np.arctan2(step[moved, 1], step[moved, 0]) % spacing
        offset = float(angles[0])
        off = (angles - offset + spacing / 2.0) % spacing - spacing / 2.0
        if not np.all(np.abs(off) <= STEP_TOL):
            raise LadderError(f"round {round_index}: its steps are not on one heading lattice")
        poses[start:end, 2] = offset
        start = end
    return poses
