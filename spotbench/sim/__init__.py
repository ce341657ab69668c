"""The PyBullet layer: world, terrain, servo actuator model, sensors, domain randomization."""
