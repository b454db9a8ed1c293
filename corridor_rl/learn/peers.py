"""Peers: Stable-Baselines3's DQN (discrete actions) and SAC (real u) as agents of this project's
experiment (docs/design.md §8), so that their rows sit in the same tables as HEDGER's.

A peer is driven through the one agent interface (`learn.agent.Agent`), not by SB3's `learn()`:
every transition of the episode loop, whoever drove it (the teacher in phase one, the peer in
phase two), goes into the model's own replay buffer, and the model trains on that buffer as
SB3's `learn()` would: after `learning_starts` transitions, `gradient_steps` gradient steps every
`train_freq` transitions (DQN: the target network every `target_update_interval` transitions).
The networks choose: DQN's Q-values go to the project's ε-greedy and greedy choice (ties
uniform, `policy.epsilon` in phase two, docs/design.md §2); SAC samples its squashed Gaussian in
training and takes its mean (deterministic) in evaluation. The project's action module does the
rest: bump avoidance, evaluation noise.

Determinism: torch runs on one thread, seeded (with SB3's `set_random_seed`) from the run's own
seed stream, so the same seed gives the same files on the same machine.

Stable-Baselines3 and torch come with the `peers` extra; without it, selecting a peer is refused
before any work starts with one line naming the command that installs it (`require_peers`).
"""

from __future__ import annotations

import importlib.util

import numpy as np

from corridor_rl.common.checks import ConfigError
from corridor_rl.learn.agent import Agent, ValueAgent
from corridor_rl.sim.actions import ActionModule, random_u
from corridor_rl.sim.env import CorridorEnv

PEERS = ("dqn", "sac", "td3")
INSTALL = "make peers (or: pip install torch==2.13.0 -e '.[peers]')"


def peers_installed() -> bool:
    return all(importlib.util.find_spec(m) is not None for m in ("stable_baselines3", "torch"))


def require_peers(name: str) -> None:
    """The one-line refusal when a peer is selected without the `peers` extra."""
    if not peers_installed():
        raise ConfigError(
            "agent",
            name,
            f"needs Stable-Baselines3 and torch, the `peers` extra; install it with {INSTALL}",
        )


class Peer:
    """What DQN and SAC share: the SB3 model, its buffer, its training cadence, saving."""

    algorithm = ""  # the SB3 class name

    def _make_model(self, config, env_config, seed: int, extra: dict):
        require_peers(config.name)
        import stable_baselines3 as sb3
        import torch
        from stable_baselines3.common.logger import Logger

        torch.set_num_threads(1)  # determinism, and a core left for others
        env = CorridorEnv.from_config(env_config)  # SB3 reads its spaces; it is never stepped
        self.model = getattr(sb3, self.algorithm)(
            "MlpPolicy",
            env,
            learning_rate=config.learning_rate,
            buffer_size=config.buffer_size,
            learning_starts=config.learning_starts,
            batch_size=config.batch_size,
            tau=config.tau,
            gamma=config.gamma,
            train_freq=config.train_freq,
            gradient_steps=config.gradient_steps,
            policy_kwargs={"net_arch": list(config.net_arch)},
            seed=int(seed),
            device="cpu",
            verbose=0,
            **extra,
        )
        self.model.set_logger(Logger(folder=None, output_formats=[]))
        self.torch = torch
        self.config = config
        self.actions = ActionModule(env.action_space, env.n_actions)

    def _tensor(self, obs):
        return self.torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(1, -1))

    def _store(self, obs, action, reward, next_obs, terminal) -> None:
        """One transition into the replay buffer, then SB3's cadence. `terminal` is the done
        flag: a cut-off episode is not done, so its last transition bootstraps (what SB3's
        `handle_timeout_termination` does with a TimeLimit)."""
        m = self.model
        m.replay_buffer.add(
            np.asarray(obs).reshape(1, -1),  # the observation space's dtype (float64)
            np.asarray(next_obs).reshape(1, -1),
            np.asarray([action], dtype=self._action_dtype).reshape(1, -1),
            np.array([reward], dtype=np.float32),
            np.array([bool(terminal)]),
            [{}],
        )
        self.n += 1
        m.num_timesteps = self.n
        m._on_step()
        c = self.config
        if self.n > c.learning_starts and self.n % c.train_freq == 0:
            steps = c.train_freq if c.gradient_steps < 0 else c.gradient_steps
            if steps > 0:
                m.train(gradient_steps=steps, batch_size=c.batch_size)

    @property
    def buffer_size(self) -> int:
        b = self.model.replay_buffer
        return b.buffer_size if b.full else b.pos

    def save(self, path) -> None:
        """The model as SB3 saves it (a .zip; the replay buffer is not in it)."""
        self.model.save(path)


class DQNPeer(Peer, ValueAgent):
    """Stable-Baselines3's DQN on the discrete actions."""

    algorithm = "DQN"
    saved_as = "dqn.zip"
    _action_dtype = np.int64

    def __init__(self, config, env_config, seed: int):
        Agent.__init__(self)
        # SB3's decaying ε is not used: phase one's teacher stands in for its random start, and
        # phase two explores with the project's ε (policy.epsilon), as every learner here does.
        self._make_model(
            config, env_config, seed, {"target_update_interval": config.target_update_interval}
        )

    def q_values(self, obs) -> np.ndarray:
        with self.torch.no_grad():
            q = self.model.q_net(self._tensor(obs))
        return q.numpy()[0].astype(np.float64)

    def learn(self, obs, action, reward, next_obs, terminal, pose=None):
        self._store(obs, int(action), reward, next_obs, terminal)


class SACPeer(Peer, Agent):
    """Stable-Baselines3's SAC on the real action u ∈ [-1, 1]."""

    algorithm = "SAC"
    saved_as = "sac.zip"
    _action_dtype = np.float32

    def __init__(self, config, env_config, seed: int):
        Agent.__init__(self)
        self._make_model(config, env_config, seed, {"ent_coef": config.ent_coef})

    def _u(self, obs, deterministic: bool) -> float:
        with self.torch.no_grad():
            u = self.model.actor(self._tensor(obs), deterministic=deterministic)
        return float(np.clip(u.numpy()[0, 0], -1.0, 1.0))

    def explore(self, obs, pose, geometry, epsilon, rng):
        """SAC's own exploration (a sample of its policy; ε is DQN's), then bump avoidance."""
        return self.actions.avoid_bump(self._u(obs, False), pose, geometry, rng)

    def greedy(self, obs, pose, geometry, rng):
        return self._u(obs, True)

    def learn(self, obs, action, reward, next_obs, terminal, pose=None):
        self._store(obs, float(action), reward, next_obs, terminal)


class TD3Peer(SACPeer):
    """Stable-Baselines3's TD3 on the real action u ∈ [-1, 1]: SAC's machinery with TD3's
    deterministic actor, which explores as SB3's `_sample_action` does (uniform u before
    `learning_starts` transitions, then the actor plus `action_noise`, none by default)."""

    algorithm = "TD3"
    saved_as = "td3.zip"

    def __init__(self, config, env_config, seed: int):
        Agent.__init__(self)
        extra = {key: getattr(config, key) for key in
                 ("policy_delay", "target_policy_noise", "target_noise_clip")}  # fmt: skip
        self._make_model(config, env_config, seed, extra)

    def _u(self, obs, deterministic: bool) -> float:
        with self.torch.no_grad():
            u = self.model.actor(self._tensor(obs))
        return float(np.clip(u.numpy()[0, 0], -1.0, 1.0))

    def explore(self, obs, pose, geometry, epsilon, rng):
        if self.n < self.config.learning_starts:
            u = random_u(rng)
        else:
            u = self._u(obs, True)
            if self.config.action_noise > 0:
                u = float(np.clip(u + rng.normal(0.0, self.config.action_noise), -1.0, 1.0))
        return self.actions.avoid_bump(u, pose, geometry, rng)
