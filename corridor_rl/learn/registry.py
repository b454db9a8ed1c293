"""Every agent kind, by `agent.name`: its config dataclass and how to build it. The one registry:
the config store (`run.config`) registers each dataclass as `agent/base_<name>`, and the
experiment builds its agent here, so a new kind is one line below and one file in conf/agent/."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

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
from corridor_rl.sim.config import EnvConfig


@dataclass(frozen=True)
class AgentKind:
    config: type
    # (agent config, env config, seed) -> the agent; the seed is the run's own agent stream
    # (run.experiment.Streams), used by the agents that draw outside the project's generators
    build: Callable[[object, EnvConfig, int], Agent]


# tabular Q-learning and the fixed controllers are the study's baselines (docs/study.md).
AGENTS: dict[str, AgentKind] = {
    "hedger": AgentKind(HedgerConfig, lambda c, env, s: Hedger(c, env.n_actions, env.actions)),
    "tabular": AgentKind(TabularConfig, lambda c, env, s: TabularQ(c, env.n_actions)),
    "controller": AgentKind(ControllerConfig, lambda c, env, s: FixedController(c, env.n_actions)),
    # the peers (docs/design.md §8): Stable-Baselines3, from the `peers` extra
    "dqn": AgentKind(DQNConfig, DQNPeer),
    "sac": AgentKind(SACConfig, SACPeer),
    "td3": AgentKind(TD3Config, TD3Peer),
}
AGENT_CONFIGS: dict[str, type] = {name: kind.config for name, kind in AGENTS.items()}


def make_agent(agent_config, env_config: EnvConfig, seed: int = 0) -> Agent:
    """The agent that `agent_config` describes, for the corridor of `env_config`."""
    return AGENTS[agent_config.name].build(agent_config, env_config, seed)


def check_agent(cfg) -> None:
    """What can be refused about the agent before a run starts: a peer without its extra."""
    if cfg.agent.name in PEERS:
        require_peers(cfg.agent.name)
