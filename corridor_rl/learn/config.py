"""The config groups of the learners and teachers (`agent/`, `teacher/`): one dataclass each.

Each agent kind's dataclass is registered as `agent/base_<name>` (see `run.config`); its
`__post_init__` checks every value once, with one line naming the key and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from corridor_rl.common.checks import is_int, is_number, require
from corridor_rl.learn.neighbors import INDEX_KINDS

N_INPUTS = 4  # HEDGER's inputs (d, w, θ, a)
VALUES = ("action", "afterstate")
ACTION_INPUTS = ("turn", "direction")


@dataclass
class HedgerConfig:
    """`agent=hedger`: HEDGER's settings (docs/design.md §3)."""

    name: str = "hedger"
    alpha: float = 0.2
    gamma: float = 0.99
    # h: one number, or one per input of the value model (afterstates: [h_d, h_w]; Q over
    # (s, a): [h_d, h_w, h_θ, h_a]); the weights are exp(−Σ_k Δ_k²/h_k²) (docs/design.md §3.1)
    bandwidth: Any = 0.06
    kappa: float = 0.01
    min_points: int = 5
    q_default: float = 0.0
    rcond: float = 1e-10
    ivh: bool = True
    q_bounds: bool = True
    index: str = "grid"
    # What HEDGER learns: Q over (s, a), the report's learner, or V over the position after the
    # move, with the action chosen by one-step lookahead through the robot's own motion
    # (docs/design.md §6.4, afterstates).
    values: str = "action"
    # HEDGER's action input: the turn, a = (i+1)/n beside θ (the report's), or the direction of
    # motion relative to the target, θ′ = (θ − (i+1)/n) mod 1 in place of θ and a
    # (docs/design.md §6.5). Which pairs go together, and with which env.actions: the value
    # models' own declarations (learn/values.py), checked with the whole config.
    action_input: str = "turn"

    def __post_init__(self):
        require(self.name == "hedger", "agent.name", self.name, "must be hedger for this agent")
        require(
            self.action_input in ACTION_INPUTS,
            "agent.action_input",
            self.action_input,
            f"must be one of {', '.join(ACTION_INPUTS)}",
        )
        require(
            self.values in VALUES,
            "agent.values",
            self.values,
            f"must be one of {', '.join(VALUES)}",
        )
        require(
            is_number(self.alpha) and 0 < self.alpha <= 1,
            "agent.alpha",
            self.alpha,
            "must be in (0, 1]",
        )
        require(
            is_number(self.gamma) and 0 <= self.gamma < 1,
            "agent.gamma",
            self.gamma,
            "must be in [0, 1)",
        )
        require(
            is_number(self.bandwidth)
            and self.bandwidth > 0
            or (
                isinstance(self.bandwidth, list | tuple)
                and len(self.bandwidth) >= 1
                and all(is_number(h) and h > 0 for h in self.bandwidth)
            ),
            "agent.bandwidth",
            self.bandwidth,
            "must be > 0, or a list of numbers > 0 (one per input of the value model)",
        )
        require(
            is_number(self.kappa) and 0 < self.kappa < 1,
            "agent.kappa",
            self.kappa,
            "must be in (0, 1)",
        )
        require(
            is_int(self.min_points) and self.min_points >= N_INPUTS + 1,
            "agent.min_points",
            self.min_points,
            f"must be an integer >= {N_INPUTS + 1} (4 inputs + intercept)",
        )
        require(
            is_number(self.q_default), "agent.q_default", self.q_default, "must be a finite number"
        )
        require(is_number(self.rcond) and self.rcond > 0, "agent.rcond", self.rcond, "must be > 0")
        require(
            self.index in INDEX_KINDS,
            "agent.index",
            self.index,
            f"must be one of {', '.join(INDEX_KINDS)}",
        )

    @property
    def bandwidths(self) -> tuple[float, ...]:
        """The bandwidth per input (one entry: the same for every input)."""
        if isinstance(self.bandwidth, list | tuple):
            return tuple(float(h) for h in self.bandwidth)
        return (self.bandwidth,)

    @property
    def h(self) -> float:
        """The bandwidth the distances are measured in: the smallest input's (with one
        bandwidth, itself); the others enter as scales of their coordinates (`scales`)."""
        return min(self.bandwidths)

    @property
    def radius(self) -> float:
        """D = h·sqrt(ln(1/κ)): beyond it a neighbour's weight would fall below κ."""
        return self.h * math.sqrt(math.log(1.0 / self.kappa))

    @property
    def h2(self) -> float:
        """h², the Gaussian's denominator in every weight."""
        return self.h * self.h

    def scales(self, n_inputs: int) -> tuple[float, float, float, float]:
        """(h/h_k)² for the four stored coordinates: Σ_k scale_k·Δ_k²/h² = Σ_k Δ_k²/h_k²; 1.0
        for one bandwidth (bit for bit the unscaled distance) and for unused coordinates."""
        hs = self.bandwidths
        if len(hs) == 1:
            return (1.0, 1.0, 1.0, 1.0)
        if len(hs) != n_inputs:
            raise ValueError(f"agent.bandwidth: {len(hs)} numbers for {n_inputs} inputs")
        h = self.h
        return tuple((h / hk) ** 2 for hk in hs) + (1.0,) * (N_INPUTS - n_inputs)


@dataclass
class TabularConfig:
    """The `agent=tabular` config group: Q-learning on a bins_d × bins_w × bins_theta grid."""

    # Coarse bins and a large step: the best of a small search (3 seeds, report schedule) over
    # α in {0.5, 1} and 8×3, 16×6, 32×6 bins of (d, w); finer grids never reach the goal.
    name: str = "tabular"
    alpha: float = 0.5
    gamma: float = 0.99
    bins_d: int = 8
    bins_w: int = 3
    bins_theta: int = 12
    q_init: float = 0.0

    def __post_init__(self):
        require(self.name == "tabular", "agent.name", self.name, "must be tabular here")
        require(
            is_number(self.alpha) and 0 < self.alpha <= 1, "agent.alpha", self.alpha,
            "must be in (0, 1]",
        )  # fmt: skip
        require(
            is_number(self.gamma) and 0 <= self.gamma < 1, "agent.gamma", self.gamma,
            "must be in [0, 1)",
        )  # fmt: skip
        for key in ("bins_d", "bins_w", "bins_theta"):
            value = getattr(self, key)
            require(is_int(value) and value >= 1, f"agent.{key}", value, "must be an integer >= 1")
        require(is_number(self.q_init), "agent.q_init", self.q_init, "must be a finite number")


CONTROLLERS = ("supplied", "scripted")


@dataclass
class ControllerConfig:
    """The `agent=controller` config group: which fixed controller drives."""

    name: str = "controller"
    controller: str = "supplied"

    def __post_init__(self):
        require(self.name == "controller", "agent.name", self.name, "must be controller here")
        require(
            self.controller in CONTROLLERS,
            "agent.controller",
            self.controller,
            f"must be one of {', '.join(CONTROLLERS)}",
        )


TEACHERS = ("supplied", "scripted", "demos")


@dataclass
class TeacherConfig:
    """Who drives in phase one (docs/design.md §6.2). `path` (a demonstration file or a folder
    of them) is read only by `demos`; `learn.teachers.check_teacher` checks the files."""

    name: str = "supplied"
    path: str | None = None

    def __post_init__(self):
        require(
            self.name in TEACHERS,
            "teacher.name",
            self.name,
            f"must be one of {', '.join(TEACHERS)}",
        )
        require(
            self.name != "demos" or bool(self.path),
            "teacher.path",
            self.path,
            "required with teacher=demos: a demonstration file or folder of them "
            "(corridor-rl drive or corridor-rl demos record writes one)",
        )


def _check_peer(c, kind: str) -> None:
    """The checks DQNConfig and SACConfig share."""
    require(c.name == kind, "agent.name", c.name, f"must be {kind} for this agent")
    require(
        is_number(c.learning_rate) and c.learning_rate > 0,
        "agent.learning_rate",
        c.learning_rate,
        "must be > 0",
    )
    for key in ("buffer_size", "batch_size", "train_freq"):
        value = getattr(c, key)
        require(is_int(value) and value >= 1, f"agent.{key}", value, "must be an integer >= 1")
    require(
        is_int(c.learning_starts) and c.learning_starts >= 0,
        "agent.learning_starts",
        c.learning_starts,
        "must be an integer >= 0",
    )
    require(
        is_int(c.gradient_steps) and c.gradient_steps >= -1,
        "agent.gradient_steps",
        c.gradient_steps,
        "must be an integer >= -1 (-1: as many as transitions since the last training)",
    )
    require(is_number(c.tau) and 0 < c.tau <= 1, "agent.tau", c.tau, "must be in (0, 1]")
    require(is_number(c.gamma) and 0 <= c.gamma < 1, "agent.gamma", c.gamma, "must be in [0, 1)")
    require(
        len(c.net_arch) >= 1 and all(is_int(n) and n >= 1 for n in c.net_arch),
        "agent.net_arch",
        list(c.net_arch),
        "must be a list of layer widths, each an integer >= 1",
    )


@dataclass
class DQNConfig:
    """`agent=dqn`: Stable-Baselines3's DQN (needs the `peers` extra; learn/peers.py).

    RL Zoo's tuned MountainCar-v0 settings (a sparse-reward task of reaching a goal, like this
    one), except: `gamma` 0.99, the project's γ (RL Zoo: 0.98); `target_update_interval` 500
    transitions (RL Zoo: 5000, which an 80-round run of about 10,000 transitions would reach
    twice). Exploration is the project's ε (`policy.epsilon`) in phase two: SB3's ε decaying
    from 1 is a random start that the teacher's phase one stands in for."""

    name: str = "dqn"
    learning_rate: float = 4e-3
    buffer_size: int = 10_000
    learning_starts: int = 1000
    batch_size: int = 128
    tau: float = 1.0
    gamma: float = 0.99
    train_freq: int = 16
    gradient_steps: int = 8
    target_update_interval: int = 500
    net_arch: list = field(default_factory=lambda: [256, 256])

    def __post_init__(self):
        _check_peer(self, "dqn")
        require(
            is_int(self.target_update_interval) and self.target_update_interval >= 1,
            "agent.target_update_interval",
            self.target_update_interval,
            "must be an integer >= 1",
        )


@dataclass
class SACConfig:
    """`agent=sac`: Stable-Baselines3's SAC on real actions (`env.actions=continuous`; needs the
    `peers` extra; learn/peers.py). SB3's defaults, 256×256 networks, the automatic entropy
    coefficient; no change."""

    name: str = "sac"
    learning_rate: float = 3e-4
    buffer_size: int = 1_000_000
    learning_starts: int = 100
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1
    ent_coef: str = "auto"
    net_arch: list = field(default_factory=lambda: [256, 256])

    def __post_init__(self):
        _check_peer(self, "sac")
        ok = self.ent_coef == "auto" or self.ent_coef.startswith("auto_")
        if not ok:
            try:
                ok = float(self.ent_coef) > 0
            except ValueError:
                ok = False
        require(ok, "agent.ent_coef", self.ent_coef, "must be auto, auto_<init> or a number > 0")
