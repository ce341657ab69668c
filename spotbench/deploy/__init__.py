"""The robot side: load an exported policy and run policy + gait + IK at the control rate, with
servo calibration and the PCA9685 output. Imports numpy and spotbench's robot/ and gait/ only (no
PyBullet, torch, Stable-Baselines3 or Gymnasium): it runs on a Raspberry Pi."""

from spotbench.deploy.bundle import ExportError
from spotbench.deploy.calibration import Calibration, ServoCalibration
from spotbench.deploy.controller import Controller
from spotbench.deploy.pca9685 import Pca9685

__all__ = ["Calibration", "Controller", "ExportError", "Pca9685", "ServoCalibration"]
