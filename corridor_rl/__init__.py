"""corridor-rl: HEDGER Q-learning with safe value-function approximation on a corridor robot."""

from gymnasium.envs.registration import register, registry

from corridor_rl.sim.env import CorridorEnv

__all__ = ["CorridorEnv"]
__version__ = "0.1.0"

if "corridor_rl/Corridor-v0" not in registry:
    register(
        id="corridor_rl/Corridor-v0",
        entry_point="corridor_rl.sim.env:CorridorEnv",
        # No max_episode_steps: the env truncates at its own `max_steps` (one time limit).
    )
