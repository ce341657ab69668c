"""The one import of PyBullet in spotbench, without its build banner on stderr."""

from spotbench.sim.quiet import silenced

with silenced(fd=2):
    import pybullet as pb
    from pybullet_utils import bullet_client

__all__ = ["bullet_client", "pb"]
