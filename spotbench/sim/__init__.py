"""The PyBullet layer: world, terrain, servo actuator model, sensors, domain randomization."""

from spotbench.sim.quiet import silent_stdout

with silent_stdout():
    import pybullet  # noqa: F401  (first import prints a banner)
