"""The config groups of the learners and teachers (`agent/`, `teacher/`): one dataclass each.

Each agent kind's dataclass is registered as `agent/base_<name>` (see `run.config`); its table
of rules (`common.checks.Rule`) says what each key takes, and its `__post_init__` checks every
value once against it, with one line naming the key and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from corridor_rl.common.checks import Rule, check, require
from corridor_rl.learn.neighbors import INDEX_KINDS

N_INPUTS = 4  # HEDGER's inputs (d, w, θ, a)
VALUES = ("action", "afterstate")
ACTION_INPUTS = ("turn", "direction")
# The learning rate and the discount, as every learner here takes them.
ALPHA = Rule(low=0, high=1, closed="right")
GAMMA = Rule(low=0, high=1, closed="left")


def name_rule(kind: str) -> Rule:
    return Rule("str", choices=(kind,), reason=f"must be {kind} for this agent")


HEDGER_RULES = {
    "name": name_rule("hedger"),
    "action_input": Rule("str", choices=ACTION_INPUTS),
    "values": Rule("str", choices=VALUES),
    "alpha": ALPHA,
    "gamma": GAMMA,
    "bandwidth": Rule(
        low=0, closed="right", form="one_or_list", note="one per input of the value model"
    ),
    "kappa": Rule(low=0, high=1, closed="neither"),
    "min_points": Rule("int", low=N_INPUTS + 1, note="4 inputs + intercept"),
    "q_default": Rule(),
    "rcond": Rule(low=0, closed="right"),
    "index": Rule("str", choices=INDEX_KINDS),
}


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
        check(self, HEDGER_RULES, "agent.")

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


TABULAR_RULES = {
    "name": name_rule("tabular"),
    "alpha": ALPHA,
    "gamma": GAMMA,
    **dict.fromkeys(("bins_d", "bins_w", "bins_theta"), Rule("int", low=1)),
    "q_init": Rule(),
}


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
        check(self, TABULAR_RULES, "agent.")


CONTROLLERS = ("supplied", "scripted")
CONTROLLER_RULES = {"name": name_rule("controller"), "controller": Rule("str", choices=CONTROLLERS)}


@dataclass
class ControllerConfig:
    """The `agent=controller` config group: which fixed controller drives."""

    name: str = "controller"
    controller: str = "supplied"

    def __post_init__(self):
        check(self, CONTROLLER_RULES, "agent.")


TEACHERS = ("supplied", "scripted", "demos")
TEACHER_RULES = {"name": Rule("str", choices=TEACHERS), "path": Rule("str", null=True)}


@dataclass
class TeacherConfig:
    """Who drives in phase one (docs/design.md §6.2). `path` (a demonstration file or a folder
    of them) is read only by `demos`; `learn.teachers.check_teacher` checks the files."""

    name: str = "supplied"
    path: str | None = None

    def __post_init__(self):
        check(self, TEACHER_RULES, "teacher.")
        require(
            self.name != "demos" or bool(self.path),
            "teacher.path",
            self.path,
            "required with teacher=demos: a demonstration file or folder of them "
            "(corridor-rl drive or corridor-rl demos record writes one)",
        )


def peer_rules(kind: str) -> dict[str, Rule]:
    """The rules the peers' configs share."""
    return {
        "name": name_rule(kind),
        "learning_rate": Rule(low=0, closed="right"),
        **dict.fromkeys(("buffer_size", "batch_size", "train_freq"), Rule("int", low=1)),
        "learning_starts": Rule("int", low=0),
        "gradient_steps": Rule(
            "int", low=-1, note="-1: as many as transitions since the last training"
        ),
        "tau": ALPHA,
        "gamma": GAMMA,
        "net_arch": Rule("int", low=1, form="list", note="the layer widths"),
    }


def ent_coef_ok(value) -> bool:
    """SB3's `ent_coef`: auto, auto_<init>, or a number > 0 written as text."""
    if value == "auto" or value.startswith("auto_"):
        return True
    try:
        return float(value) > 0
    except ValueError:
        return False


DQN_RULES = {**peer_rules("dqn"), "target_update_interval": Rule("int", low=1)}
SAC_RULES = {
    **peer_rules("sac"),
    "ent_coef": Rule("str", test=ent_coef_ok, reason="must be auto, auto_<init> or a number > 0"),
}
TD3_RULES = {
    **peer_rules("td3"),
    "policy_delay": Rule("int", low=1),
    **dict.fromkeys(("target_policy_noise", "target_noise_clip", "action_noise"), Rule(low=0)),
}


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
        check(self, DQN_RULES, "agent.")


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
        check(self, SAC_RULES, "agent.")


@dataclass
class TD3Config:
    """`agent=td3`: Stable-Baselines3's TD3 on real actions (`env.actions=continuous`; needs the
    `peers` extra; learn/peers.py). SB3's defaults, unchanged: 400×300 networks (the paper's),
    the actor updated every `policy_delay` critic updates with target policy smoothing, and no
    exploration noise (`action_noise` 0; SB3's `action_noise=None`); before `learning_starts`
    transitions it drives uniformly at random, as SB3 does."""

    name: str = "td3"
    learning_rate: float = 1e-3
    buffer_size: int = 1_000_000
    learning_starts: int = 100
    batch_size: int = 256
    tau: float = 0.005
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1
    policy_delay: int = 2
    target_policy_noise: float = 0.2
    target_noise_clip: float = 0.5
    action_noise: float = 0.0  # the std of Gaussian exploration noise on u; 0: none
    net_arch: list = field(default_factory=lambda: [400, 300])

    def __post_init__(self):
        check(self, TD3_RULES, "agent.")
