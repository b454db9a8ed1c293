"""The structured config behind `conf/`: `TrainConfig`, the run's own groups, and Hydra's store.

The dataclasses of the simulator (`sim.config`) and of the agents and teachers (`learn.config`)
live beside what they configure; this module puts them together, with the groups that belong to
the experiment itself (policy, schedule, eval), and is the only place defaults live besides them.

Each dataclass is registered in Hydra's ConfigStore as `base_<group>` in its group (the agent
group holds one dataclass per agent kind, `base_<name>`); every YAML file in `conf/<group>/`
starts from it through its `defaults` list, so an unknown key or a wrong type fails at
composition with Hydra's own message, and a YAML file only states what differs. `build` then
rejects keys added with `+` and builds the dataclasses, whose `__post_init__` checks each value
once against the class's table of rules (`common.checks`), raising one `ConfigError` before any
work starts.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from corridor_rl.common.checks import Rule, check, config_error_from, require, unknown_key
from corridor_rl.learn.config import HedgerConfig, TeacherConfig
from corridor_rl.learn.registry import AGENT_CONFIGS, check_combination
from corridor_rl.sim.config import EnvConfig


@dataclass
class PolicyConfig:
    """Learned control in phase two (docs/design.md §2)."""

    epsilon: float = 0.1

    def __post_init__(self):
        check(self, {"epsilon": Rule(low=0, high=1)}, "policy.")


SCHEDULE_RULES = {
    **dict.fromkeys(("phase1_rounds", "phase2_rounds", "stop_after"), Rule("int", low=0)),
    "stop_within": Rule(low=1, null=True, reason="must be null or a multiple of the optimum >= 1"),
    "max_env_steps": Rule("int", low=1, null=True),
}


@dataclass
class ScheduleConfig:
    """The two phases (docs/design.md §4)."""

    phase1_rounds: int = 30
    phase2_rounds: int = 50
    # A budget that ends early (the peers' long budget, docs/design.md §8): stop at the first
    # evaluation from round `stop_after` on whose mean steps is within `stop_within` × the
    # optimum, or at the first evaluation once training has taken `max_env_steps` steps.
    stop_within: float | None = None
    stop_after: int = 0
    max_env_steps: int | None = None

    def __post_init__(self):
        check(self, SCHEDULE_RULES, "schedule.")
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

    @property
    def stops_early(self) -> bool:
        return self.stop_within is not None or self.max_env_steps is not None

    def stop(self, round_: int, mean_steps: float, env_steps: int, optimum: int) -> bool:
        """Whether the run ends after the evaluation of `round_` (see stop_within)."""
        within = self.stop_within is not None and mean_steps <= self.stop_within * optimum
        spent = self.max_env_steps is not None and env_steps >= self.max_env_steps
        return (within and round_ >= self.stop_after) or spent

    def phase(self, round_: int) -> int:
        """1 for supplied control (and the evaluation before training), 2 for learned."""
        return 1 if round_ <= self.phase1_rounds else 2


EVAL_RULES = {
    "every": Rule("int", low=1),
    "episodes": Rule("int", low=1),
    "noise": Rule(low=0, high=1),
}


@dataclass
class EvalConfig:
    """How the learner is measured (docs/design.md §2 and 4)."""

    every: int = 5
    episodes: int = 5
    noise: float = 0.05

    def __post_init__(self):
        check(self, EVAL_RULES, "eval.")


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
        check(self, {"seed": Rule("int", low=0)})
        require(
            type(self.agent) in AGENT_CONFIGS.values(),
            "agent",
            type(self.agent).__name__,
            f"must be one of the agent configs: {', '.join(AGENT_CONFIGS)}",
        )
        # which agent, action space and teacher go together: their own declarations
        check_combination(self.agent, self.env, self.teacher)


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


def reject_unknown_keys(node: DictConfig, schema: type, prefix: str = "") -> None:
    """Hydra lets `+key=value` add keys to a structured config; no key outside it is used."""
    _reject_unknown(OmegaConf.to_container(node, resolve=False), schema, prefix)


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
    base = OmegaConf.structured(TrainConfig)  # the class: no cross-check of the defaults here
    base.agent = OmegaConf.structured(agent_schema(name))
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
