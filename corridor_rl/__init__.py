"""corridor-rl: HEDGER Q-learning with safe value-function approximation on a corridor robot.

Importing the package is cheap (neither numba nor Gymnasium): the command line's start-up
depends on it. The env, `corridor_rl/Corridor-v0`, is registered with Gymnasium by its entry
point string, so registering never imports the simulator: here when Gymnasium is already
imported, and by `corridor_rl.sim.env` (which imports Gymnasium) otherwise.
"""

import sys

__all__ = ["CorridorEnv", "register_env"]
__version__ = "0.1.0"  # the only place it is written (pyproject.toml reads it from here)

ENV_ID = "corridor_rl/Corridor-v0"


def register_env() -> None:
    """Register `corridor_rl/Corridor-v0` with Gymnasium, once."""
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        register(
            id=ENV_ID,
            entry_point="corridor_rl.sim.env:CorridorEnv",
            # No max_episode_steps: the env truncates at its own `max_steps` (one time limit).
        )


def __getattr__(name: str):
    if name == "CorridorEnv":  # imported on first use: it brings numba and Gymnasium
        from corridor_rl.sim.env import CorridorEnv

        return CorridorEnv
    raise AttributeError(f"module 'corridor_rl' has no attribute {name!r}")


if "gymnasium" in sys.modules:  # `import gymnasium; import corridor_rl; gym.make(ENV_ID)`
    register_env()
