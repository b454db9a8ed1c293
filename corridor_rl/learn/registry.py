"""Every agent kind, by `agent.name`: its config dataclass, how to build it and which action
spaces it takes. The one registry: the config store (`run.config`) registers each dataclass as
`agent/base_<name>`, the experiment builds its agent here, and the config check of which
combinations run (`check_combination`) reads the kinds' declarations, HEDGER's value models'
(`learn.values`) and the teachers' (`learn.teachers`), so a new kind is one line below and one
file in conf/agent/ (a new HEDGER value model: one class in learn/values.py)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from corridor_rl.common.checks import require
from corridor_rl.learn.agent import Agent
from corridor_rl.learn.config import (
    ControllerConfig,
    DQNConfig,
    HedgerConfig,
    SACConfig,
    TabularConfig,
    TD3Config,
)
from corridor_rl.learn.controllers import FixedController
from corridor_rl.learn.hedger import Hedger
from corridor_rl.learn.peers import PEERS, DQNPeer, SACPeer, TD3Peer, require_peers
from corridor_rl.learn.tabular import TabularQ
from corridor_rl.learn.teachers import TEACHERS
from corridor_rl.learn.values import VALUE_MODELS, ValueModel, bandwidth_scales, model_for
from corridor_rl.sim.config import EnvConfig
from corridor_rl.sim.env import CorridorEnv


@dataclass(frozen=True)
class AgentKind:
    config: type
    # (agent config, env config, seed) -> the agent; the seed is the run's own agent stream
    # (run.experiment.Streams), used by the agents that draw outside the project's generators
    build: Callable[[object, EnvConfig, int], Agent]
    # the env.actions it takes (HEDGER: its value models', `hedger_actions`)
    actions: Callable[[object], tuple[str, ...]]


def hedger_actions(config) -> tuple[str, ...]:
    """The action spaces of the HEDGER value models that agent.values and agent.action_input
    select (a `ConfigError` when they select none)."""
    takes = tuple(
        m.actions
        for m in VALUE_MODELS
        if (m.values, m.action_input) == (config.values, config.action_input)
    )
    if not takes:
        model_for(config.values, config.action_input, "discrete")  # raises, naming what is
    return takes


def hedger_model(config, env: EnvConfig) -> type[ValueModel]:
    """The value model of a HEDGER config in the corridor of `env`."""
    return model_for(config.values, config.action_input, env.actions)


def build_hedger(config, env: EnvConfig, seed: int = 0) -> Hedger:
    """HEDGER with the value model its config selects, in the corridor of `env`."""
    return Hedger(config, env.n_actions, env.actions, CorridorEnv.from_config(env).task)


def _takes(*actions):
    return lambda config: actions


# tabular Q-learning and the fixed controllers are the study's baselines (docs/study.md).
AGENTS: dict[str, AgentKind] = {
    "hedger": AgentKind(HedgerConfig, build_hedger, hedger_actions),
    "tabular": AgentKind(
        TabularConfig, lambda c, env, s: TabularQ(c, env.n_actions), _takes("discrete")
    ),
    "controller": AgentKind(
        ControllerConfig, lambda c, env, s: FixedController(c, env.n_actions), _takes("discrete")
    ),
    # the peers (docs/design.md §8): Stable-Baselines3, from the `peers` extra
    "dqn": AgentKind(DQNConfig, DQNPeer, _takes("discrete")),
    "sac": AgentKind(SACConfig, SACPeer, _takes("continuous")),
    "td3": AgentKind(TD3Config, TD3Peer, _takes("continuous")),
}
AGENT_CONFIGS: dict[str, type] = {name: kind.config for name, kind in AGENTS.items()}


def make_agent(agent_config, env_config: EnvConfig, seed: int = 0) -> Agent:
    """The agent that `agent_config` describes, for the corridor of `env_config`."""
    return AGENTS[agent_config.name].build(agent_config, env_config, seed)


def check_combination(agent, env: EnvConfig, teacher) -> None:
    """Whether the agent, the action space and the teacher go together, from what each
    declares; one `ConfigError` naming the key otherwise."""
    actions = env.actions
    takes = AGENTS[agent.name].actions(agent)
    if agent.name == "hedger":
        model_for(agent.values, agent.action_input, actions)  # names the HEDGER key at fault
    takers = [name for name, kind in AGENTS.items() if actions in _all_actions(kind)]
    require(
        actions in takes,
        "env.actions",
        actions,
        f"{actions} actions work with {' or '.join(f'agent={n}' for n in takers)}; "
        f"agent={agent.name} needs env.actions={' or '.join(takes)}",
    )
    teacher_takes = TEACHERS[teacher.name].actions
    require(
        actions in teacher_takes,
        "teacher.name",
        teacher.name,
        f"takes env.actions={' or '.join(teacher_takes)}, not {actions}; "
        f"{actions} actions work with "
        + " or ".join(f"teacher={n}" for n, t in TEACHERS.items() if actions in t.actions),
    )
    if agent.name == "hedger":
        model = model_for(agent.values, agent.action_input, actions)
        bandwidth_scales(agent, model)  # one bandwidth, or one per input of the model
        require(
            teacher.name in model.teachers,
            "teacher.name",
            teacher.name,
            f"{model.label()} learns from teacher={' or '.join(model.teachers)}",
        )


def _all_actions(kind: AgentKind) -> tuple[str, ...]:
    """Every action space an agent kind takes, over every config of it (HEDGER: any model)."""
    if kind.config is HedgerConfig:
        return tuple(m.actions for m in VALUE_MODELS)
    return kind.actions(None)


def check_agent(cfg) -> None:
    """What can be refused about the agent before a run starts: a peer without its extra."""
    if cfg.agent.name in PEERS:
        require_peers(cfg.agent.name)
