"""spotbench: reinforcement-learning locomotion for the low-cost, servo-driven SpotMicro.

Importing the package registers the Gymnasium environment `spotbench/SpotMicro-v0`. Without
Gymnasium installed (the robot side: spotbench.deploy on a Raspberry Pi) it registers nothing.
"""

__version__ = "0.1.0"

try:
    from gymnasium.envs.registration import register
except ImportError:
    pass
else:
    from spotbench.envs.config import EnvConfig

    register(
        id="spotbench/SpotMicro-v0",
        entry_point="spotbench.envs.spot_env:SpotMicroEnv",
        max_episode_steps=EnvConfig.horizon,
    )
