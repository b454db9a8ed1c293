"""The structured configs behind `conf/`: one dataclass per group, checked when built.

Hydra composes `conf/config.yaml` against `TrainConfig`, so an unknown key or a wrong type fails
at composition; `build` then rejects keys added with `+` and builds these dataclasses, whose
`__post_init__` range checks raise one `ConfigError` before any work starts.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from corridor_rl.checks import config_error_from, is_int, is_number, require, unknown_key
from corridor_rl.env import CorridorEnv, check_arguments
from corridor_rl.hedger import HedgerConfig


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
    # [x, y, radius] discs that block like a wall (SPEC.md 6.3); conf/env/pillar.yaml, slalom.yaml
    # Typed loosely: OmegaConf refuses an int inside a nested float list; check_obstacles checks.
    obstacles: list = field(default_factory=list)

    def __post_init__(self):
        check_arguments(**self.__dict__, prefix="env.")

    def make(self) -> CorridorEnv:
        return CorridorEnv(**self.__dict__)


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


@dataclass
class TrainConfig:
    """Everything one run needs. `seed` fixes every random draw."""

    env: EnvConfig = field(default_factory=EnvConfig)
    agent: HedgerConfig = field(default_factory=HedgerConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    seed: int = 0
    progress: bool = True  # a tqdm bar over rounds, shown only on a terminal
    resume: bool = False  # skip a run whose directory already holds it, completed

    def __post_init__(self):
        require(is_int(self.seed) and self.seed >= 0, "seed", self.seed, "must be an integer >= 0")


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
        if dataclasses.is_dataclass(hints[key]) and isinstance(value, dict):
            _reject_unknown(value, hints[key], prefix=f"{prefix}{key}.")


def register_configs() -> None:
    ConfigStore.instance().store(name="base_config", node=TrainConfig)
