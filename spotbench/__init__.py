"""spotbench: reinforcement-learning locomotion for the low-cost, servo-driven SpotMicro.

Importing the package registers the Gymnasium environment `spotbench/SpotMicro-v0`.
"""

from gymnasium.envs.registration import register

from spotbench.envs.config import EnvConfig

__version__ = "0.1.0"

register(
    id="spotbench/SpotMicro-v0",
    entry_point="spotbench.envs.spot_env:SpotMicroEnv",
    max_episode_steps=EnvConfig.horizon,
)
