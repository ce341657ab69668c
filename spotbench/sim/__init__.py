"""The physics, behind one small world interface with one module per engine (PyBullet, the
default, in world.py; MuJoCo in mujoco_world.py): terrain, servo actuator model, sensors, domain
randomization. Nothing above sim/ knows which engine runs."""
