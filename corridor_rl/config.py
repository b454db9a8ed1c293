"""The structured configs behind `conf/`: one dataclass per group, the only place defaults live.

Each dataclass is registered in Hydra's ConfigStore as `base_<group>` in its group (the agent
group holds one dataclass per agent kind, `base_<name>`); every YAML file in `conf/<group>/`
starts from it through its `defaults` list, so an unknown key or a wrong type fails at
composition with Hydra's own message, and a YAML file only states what differs. `build` then
rejects keys added with `+` and builds the dataclasses, whose `__post_init__` range checks raise
one `ConfigError` before any work starts: each value is checked there, once.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from corridor_rl.checks import config_error_from, is_int, is_number, require, unknown_key
from corridor_rl.controllers import ControllerConfig
from corridor_rl.env import CorridorEnv, check_arguments
from corridor_rl.neighbors import INDEX_KINDS
from corridor_rl.tabular import TabularConfig

N_INPUTS = 4  # HEDGER's inputs (d, w, θ, a)


@dataclass
class EnvConfig:
    """The corridor (SPEC.md section 1)."""

    width: float = 300.0
    length: float = 800.0
    robot_radius: float = 10.0
    speed: float = 10.0
    reward_depth: float = 50.0
    goal_reward: float = 10.0
    start_x: float = 150.0
    start_y: float = 40.0
    n_actions: int = 12
    max_steps: int = 2000
    actions: str = "discrete"  # or "continuous": u in [-1, 1] (SPEC.md 6.1)
    # [x, y, radius] discs that block like a wall (SPEC.md 6.3); conf/env/pillar.yaml, slalom.yaml
    # Typed loosely: OmegaConf refuses an int inside a nested float list; check_obstacles checks.
    obstacles: list = field(default_factory=list)

    def __post_init__(self):
        check_arguments(**self.__dict__, prefix="env.")

    def make(self) -> CorridorEnv:
        return CorridorEnv(**self.__dict__)


@dataclass
class HedgerConfig:
    """`agent=hedger`: HEDGER's settings (SPEC.md section 3)."""

    name: str = "hedger"
    alpha: float = 0.2
    gamma: float = 0.99
    bandwidth: float = 0.06
    kappa: float = 0.01
    min_points: int = 5
    q_default: float = 0.0
    rcond: float = 1e-10
    ivh: bool = True
    q_bounds: bool = True
    index: str = "grid"

    def __post_init__(self):
        require(self.name == "hedger", "agent.name", self.name, "must be hedger for this agent")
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
            is_number(self.bandwidth) and self.bandwidth > 0,
            "agent.bandwidth",
            self.bandwidth,
            "must be > 0",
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
    def radius(self) -> float:
        """D = h·sqrt(ln(1/κ)): beyond it a neighbour's weight would fall below κ."""
        return self.bandwidth * math.sqrt(math.log(1.0 / self.kappa))


# Every agent kind, by `agent.name`: its config dataclass (registered as agent/base_<name>).
# tabular Q-learning and the fixed controllers are the study's baselines (docs/study.md).
AGENT_CONFIGS: dict[str, type] = {
    "hedger": HedgerConfig,
    "tabular": TabularConfig,
    "controller": ControllerConfig,
}


@dataclass
class PolicyConfig:
    """Learned control in phase two (SPEC.md section 2)."""

    epsilon: float = 0.1

    def __post_init__(self):
        require(
            is_number(self.epsilon) and 0 <= self.epsilon <= 1,
            "policy.epsilon",
            self.epsilon,
            "must be in [0, 1]",
        )


@dataclass
class ScheduleConfig:
    """The two phases (SPEC.md section 4)."""

    phase1_rounds: int = 30
    phase2_rounds: int = 50

    def __post_init__(self):
        for key in ("phase1_rounds", "phase2_rounds"):
            value = getattr(self, key)
            require(
                is_int(value) and value >= 0, f"schedule.{key}", value, "must be an integer >= 0"
            )
        require(
            self.total >= 1,
            "schedule.phase2_rounds",
            self.phase2_rounds,
            f"must be >= 1 when schedule.phase1_rounds={self.phase1_rounds} "
            "(at least one training round in all)",
        )

    @property
    def total(self) -> int:
        return self.phase1_rounds + self.phase2_rounds

    def phase(self, round_: int) -> int:
        """1 for supplied control (and the evaluation before training), 2 for learned."""
        return 1 if round_ <= self.phase1_rounds else 2


@dataclass
class EvalConfig:
    """How the learner is measured (SPEC.md sections 2 and 4)."""

    every: int = 5
    episodes: int = 5
    noise: float = 0.05

    def __post_init__(self):
        require(
            is_int(self.every) and self.every >= 1,
            "eval.every",
            self.every,
            "must be an integer >= 1",
        )
        require(
            is_int(self.episodes) and self.episodes >= 1,
            "eval.episodes",
            self.episodes,
            "must be an integer >= 1",
        )
        require(
            is_number(self.noise) and 0 <= self.noise <= 1,
            "eval.noise",
            self.noise,
            "must be in [0, 1]",
        )


TEACHERS = ("supplied", "scripted", "demos")


@dataclass
class TeacherConfig:
    """Who drives in phase one (SPEC.md section 6.2). `path` (a demonstration file or a folder
    of them) is read only by `demos`; `corridor_rl.teachers.check_teacher` checks the files."""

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


@dataclass
class TrainConfig:
    """Everything one run needs. `seed` fixes every random draw."""

    env: EnvConfig = field(default_factory=EnvConfig)
    agent: Any = field(default_factory=HedgerConfig)  # one of AGENT_CONFIGS, by agent.name
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    teacher: TeacherConfig = field(default_factory=TeacherConfig)
    seed: int = 0
    progress: bool = True  # a tqdm bar over rounds, shown only on a terminal
    resume: bool = False  # skip a run whose directory already holds it, completed

    def __post_init__(self):
        require(is_int(self.seed) and self.seed >= 0, "seed", self.seed, "must be an integer >= 0")
        require(
            type(self.agent) in AGENT_CONFIGS.values(),
            "agent",
            type(self.agent).__name__,
            f"must be one of the agent configs: {', '.join(AGENT_CONFIGS)}",
        )
        require(
            self.env.actions == "discrete"
            or (self.agent.name == "hedger" and self.teacher.name == "supplied"),
            "env.actions",
            self.env.actions,
            "continuous actions work with agent=hedger and teacher=supplied only",
        )


# Keys that say how a run is shown or resumed, not what it computes.
PRESENTATION_KEYS = ("progress", "resume")


def build(cfg: DictConfig) -> TrainConfig:
    """The checked `TrainConfig` of a composed config (Hydra's own `hydra` node removed).

    Raises one `ConfigError` for an unknown key, a wrong type or a value out of range."""
    reject_unknown_keys(cfg, TrainConfig)
    try:
        return OmegaConf.to_object(cfg)
    except OmegaConfBaseException as ex:  # e.g. an interpolation that does not resolve
        raise config_error_from(ex, config=cfg) from None


def reject_unknown_keys(node: DictConfig, schema: type) -> None:
    """Hydra lets `+key=value` add keys to a structured config; no key outside it is used."""
    _reject_unknown(OmegaConf.to_container(node, resolve=False), schema, prefix="")


def _reject_unknown(raw: dict, schema: type, prefix: str) -> None:
    hints = typing.get_type_hints(schema)
    for key, value in raw.items():
        if key not in hints:
            raise unknown_key(f"{prefix}{key}", value, schema)
        child = hints[key]
        if schema is TrainConfig and key == "agent" and isinstance(value, dict):
            child = agent_schema(value.get("name", "hedger"))
        if dataclasses.is_dataclass(child) and isinstance(value, dict):
            _reject_unknown(value, child, prefix=f"{prefix}{key}.")


def agent_schema(name) -> type:
    """The config dataclass of agent kind `name`."""
    require(name in AGENT_CONFIGS, "agent.name", name, f"must be one of {', '.join(AGENT_CONFIGS)}")
    return AGENT_CONFIGS[name]


def structured(config) -> DictConfig:
    """A saved or plain config (e.g. a run's .hydra/config.yaml) merged onto the schema of its
    agent kind, for `OmegaConf.to_object` to build and check."""
    agent = config.get("agent") or {}
    name = agent.get("name", "hedger") if hasattr(agent, "get") else "hedger"
    base = OmegaConf.structured(TrainConfig(agent=agent_schema(name)()))
    return OmegaConf.merge(base, config)


GROUPS = {
    "env": EnvConfig,
    "policy": PolicyConfig,
    "schedule": ScheduleConfig,
    "eval": EvalConfig,
    "teacher": TeacherConfig,
}


def register_configs() -> None:
    """Hydra's structured-config pattern: the top level as `base_config`, each group's
    dataclass as `base_<group>` in its group, each agent kind as `agent/base_<name>`."""
    cs = ConfigStore.instance()
    base = OmegaConf.structured(TrainConfig)
    base.agent = None  # the agent group fills it with its kind's own schema (agent/base_<name>)
    cs.store(name="base_config", node=base)
    for group, node in GROUPS.items():
        cs.store(group=group, name=f"base_{group}", node=node)
    for name, node in AGENT_CONFIGS.items():
        cs.store(group="agent", name=f"base_{name}", node=node)
