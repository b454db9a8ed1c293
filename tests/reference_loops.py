"""Reference episode loops for the tests: plain Python, written from the spec, which the
compiled episodes must match move for move and draw for draw.

The discrete reference is the agents' own Python loop (`Agent.train_episode`/`eval_episode`,
called past HEDGER's compiled override). Continuous actions always run compiled in the tool
(they take HEDGER with the supplied teacher), so their Python twin lives only here.
"""

from __future__ import annotations

import numpy as np

from corridor_rl import kernels
from corridor_rl.learn.agent import Agent, Episode
from corridor_rl.learn.teachers import Supplied
from corridor_rl.sim.actions import avoid_bump_u, random_u, supplied_u


def compiled_train(env, agent, supplied: bool, epsilon, rng) -> Episode:
    return agent.train_episode(env, Supplied() if supplied else None, epsilon, rng)


def compiled_eval(env, agent, noise, rng, record) -> Episode:
    return agent.eval_episode(env, noise, rng, record)


def python_train(env, agent, teacher, epsilon, rng, k=0) -> Episode:
    return Agent.train_episode(agent, env, teacher, epsilon, rng, k)


def python_eval(env, agent, noise, rng, record) -> Episode:
    return Agent.eval_episode(agent, env, noise, rng, record)


def greedy_u(agent, obs, rng):
    """The maximiser's u, or a uniform u when no lattice point was `ok`; with its scope."""
    best = agent.best_action(obs)
    if best.reason == kernels.OK:
        return float(best.u), best.scope
    return random_u(rng), best.scope


def train_episode_python_u(env, agent, supplied, epsilon, rng) -> Episode:
    obs, info = env.reset()
    ret, steps = 0.0, 0
    while True:
        pose = info["pose"]
        scope = None
        if supplied:
            u = supplied_u(pose[2], rng)
        elif rng.random() < epsilon:
            u = random_u(rng)
        else:
            u, scope = greedy_u(agent, obs, rng)
        u = avoid_bump_u(u, pose, env.geometry, rng)  # the action actually taken
        next_obs, reward, terminated, truncated, info = env.step(np.array([u]))
        agent.update(obs, u, reward, next_obs, terminated, scope)
        ret += reward
        steps += 1
        obs = next_obs
        if terminated or truncated:
            return Episode(steps, bool(terminated), ret)


def eval_episode_python_u(env, agent, noise, rng, record) -> Episode:
    obs, info = env.reset()
    ret, steps = 0.0, 0
    poses = [info["pose"]] if record else None
    while True:
        pose = info["pose"]
        if rng.random() < noise:
            u = random_u(rng)
        else:
            u, _ = greedy_u(agent, obs, rng)
        u = avoid_bump_u(u, pose, env.geometry, rng)
        obs, reward, terminated, truncated, info = env.step(np.array([u]))
        ret += reward
        steps += 1
        if record:
            poses.append(info["pose"])
        if terminated or truncated:
            return Episode(steps, bool(terminated), ret, poses)
