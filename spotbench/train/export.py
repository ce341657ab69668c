"""A finished run's policy for the robot, as arrays and JSON in spotbench.deploy's format
(spotbench/deploy/bundle.py), which executes nothing when read: what `spotbench export RUN_DIR
--out DIR` writes (commands/robot_cmd.py), and what a shareable study keeps of each finished run
(study/share.py).

What is read out of Stable-Baselines3 (the deterministic action of `predict`, for each algorithm):
  ARS  policy.action_net (sb3-contrib LinearPolicy: one bias-free linear layer), clipped
  SAC  actor.latent_pi + actor.mu, tanh, rescaled to the action bounds
  PPO  mlp_extractor.policy_net + action_net (the Gaussian's mean), clipped
and the VecNormalize observation filter, whichever algorithm was trained with one. Before anything
is written, the numpy policy is run beside SB3's on observations drawn across the sensor ranges.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize
from torch import nn

import spotbench
from spotbench.deploy.bundle import sha256, write_export
from spotbench.deploy.calibration import Calibration
from spotbench.deploy.controller import robot_parameters
from spotbench.deploy.policy import MlpPolicy
from spotbench.envs.config import EnvConfig, run_engine
from spotbench.envs.spot_env import observation_bounds, observation_dim
from spotbench.errors import UsageError
from spotbench.gait.bezier import ACTION_DIM
from spotbench.gait.command import COMMAND_NAMES, COMMAND_UNITS
from spotbench.robot import spec as robot
from spotbench.train.policies import MODEL_FILE, load_model, policy_from_model
from spotbench.train.rundir import read_json

VERIFY_OBSERVATIONS = 256
VERIFY_TOLERANCE = 1e-5
_ACTIVATIONS = {nn.ReLU: "relu", nn.Tanh: "tanh"}


def export_run(run_dir: Path, out: Path, force: bool = False, run_name: str | None = None) -> Path:
    """Export a finished run's final policy into `out`. The export names its source run by
    `run_name` (default: the run directory's absolute path) and carries the run's commit and
    fingerprint when its config.json has them."""
    run_dir = Path(run_dir)
    model, normalizer, config = load_model(run_dir)
    status = read_json(run_dir / "status.json")
    source = {
        "run": run_name if run_name is not None else str(run_dir.resolve()),
        "algo": config["algo"],
        "scenario": config["scenario"],
        "seed": config["seed"],
        "env_steps": status.get("env_steps"),
        "engine": run_engine(config, run_dir / "config.json"),
        "model_sha256": sha256(run_dir / MODEL_FILE),
        "versions": config["versions"],
        **{key: config[key] for key in ("commit", "fingerprint") if key in config},
    }
    return export_model(model, normalizer, config["env"], out, source, force)


def export_model(
    model: BaseAlgorithm,
    normalizer: VecNormalize | None,
    env: EnvConfig | dict[str, Any],
    out: Path,
    source: dict[str, Any],
    force: bool = False,
) -> Path:
    """Export any ARS, SAC or PPO model trained in the environment `env` (its config or the
    config.json record of it), after checking the numpy policy against SB3's."""
    env = asdict(env) if isinstance(env, EnvConfig) else env
    observation = observation_layout(env)
    if model.observation_space.shape != (len(observation["low"]),) or model.action_space.shape != (ACTION_DIM,):
        raise UsageError(
            f"the model reads {model.observation_space.shape} and writes {model.action_space.shape}; "
            f"the environment has {len(observation['low'])} observation and {ACTION_DIM} action values"
        )
    layers, squash = actor_modules(model)
    arrays: dict[str, np.ndarray] = {}
    policy: dict[str, Any] = {
        "layers": [],
        "squash": squash,
        "action_low": model.action_space.low.tolist(),
        "action_high": model.action_space.high.tolist(),
    }
    for i, (weight, bias, activation) in enumerate(layers):
        arrays[f"policy.{i}.weight"] = weight
        if bias is not None:
            arrays[f"policy.{i}.bias"] = bias
        policy["layers"].append(
            {
                "weight": f"policy.{i}.weight",
                "bias": f"policy.{i}.bias" if bias is not None else None,
                "activation": activation,
            }
        )
    norm = None
    if normalizer is not None and normalizer.norm_obs:
        arrays["normalizer.mean"], arrays["normalizer.var"] = normalizer.obs_rms.mean, normalizer.obs_rms.var
        norm = {
            "mean": "normalizer.mean",
            "var": "normalizer.var",
            "epsilon": float(normalizer.epsilon),
            "clip": float(normalizer.clip_obs),
        }
    _verify(MlpPolicy.from_spec(policy, norm, arrays), policy_from_model(model, normalizer), observation)
    spec = {
        "spotbench_version": spotbench.__version__,
        "source": source,
        "control_dt": env["control_dt"],
        "observation": observation,
        "normalizer": norm,
        "policy": policy,
        "action": action_semantics(),
        "gait": env["gait"],
        "termination": env["termination"],
        "robot": robot_parameters(),
        # a steering policy's commands (ranges, resampling, tracking terms), absent for the paper's
        **({"commands": env["command_config"]} if command_ranges(env) is not None else {}),
    }
    return write_export(out, spec, arrays, Calibration.ds3218().as_dict(), force)


def actor_modules(model: BaseAlgorithm) -> tuple[list[tuple[np.ndarray, np.ndarray | None, str]], str]:
    """(weight, bias, activation) per dense layer of the deterministic actor, and its squashing."""
    from sb3_contrib.ars.policies import ARSPolicy
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor
    from stable_baselines3.sac.policies import SACPolicy

    policy = model.policy
    if isinstance(policy, ARSPolicy):
        extractor, modules, squash = policy.features_extractor, list(policy.action_net), policy.squash_output
        if squash:  # create_mlp ends a squashed net with Tanh: the "tanh" squash below applies it
            modules = modules[:-1]
    elif isinstance(policy, SACPolicy) and not policy.actor.use_sde:
        extractor, modules, squash = policy.actor.features_extractor, [*policy.actor.latent_pi, policy.actor.mu], True
    elif isinstance(policy, ActorCriticPolicy) and not policy.use_sde:
        extractor, modules, squash = (
            policy.pi_features_extractor,
            [*policy.mlp_extractor.policy_net, policy.action_net],
            policy.squash_output,
        )
    else:
        raise UsageError(
            f"cannot export a {type(policy).__name__} (gSDE or an unknown policy): "
            "ARS LinearPolicy/MlpPolicy, SAC and PPO MlpPolicy are supported"
        )
    if not isinstance(extractor, FlattenExtractor):
        raise UsageError(
            f"cannot export a policy with a {type(extractor).__name__} feature extractor (only flat observations)"
        )
    layers: list[list[Any]] = []
    for module in modules:
        if isinstance(module, nn.Linear):
            bias = module.bias.detach().cpu().numpy().astype(np.float64) if module.bias is not None else None
            layers.append([module.weight.detach().cpu().numpy().astype(np.float64), bias, "identity"])
        elif type(module) in _ACTIVATIONS and layers and layers[-1][2] == "identity":
            layers[-1][2] = _ACTIVATIONS[type(module)]
        elif not isinstance(module, nn.Identity):
            raise UsageError(
                f"cannot export a policy with a {type(module).__name__} layer (dense layers with ReLU or tanh only)"
            )
    return [tuple(layer) for layer in layers], "tanh" if squash else "clip"


def observation_layout(env: dict[str, Any]) -> dict[str, Any]:
    """What each observation value is, in order, where it comes from (a sensor, or the gait the
    controller runs) and its full-scale bounds: SpotMicroEnv's observation, described."""
    legs = robot.LEG_NAMES
    segments = [
        {
            "name": "imu",
            "source": "sensor",
            "values": ["roll", "pitch", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"],
            "units": ["rad"] * 2 + ["rad/s"] * 3 + ["m/s^2"] * 3,
            "meaning": (
                "roll and pitch (ZYX Euler angles of the body); body-frame angular rate; "
                "body-frame specific force (+9.81 m/s^2 along z at rest)"
            ),
        },
        {
            "name": "leg_phases",
            "source": "gait",
            "values": [f"phase_{leg}" for leg in legs],
            "units": ["cycle"] * 4,
            "meaning": "gait phase of each leg in [0, 1); the controller's own gait clock",
        },
    ]
    if env["contact_sensing"]:
        segments.append(
            {
                "name": "contacts",
                "source": "sensor",
                "values": [f"contact_{leg}" for leg in legs],
                "units": ["0/1"] * 4,
                "meaning": "foot switch closed (1) or open (0)",
            }
        )
    if env["joint_observations"]:
        joints = robot_parameters()["joint_names"]
        segments.append(
            {
                "name": "joint_angles",
                "source": "sensor",
                "values": joints,
                "units": ["rad"] * len(joints),
                "meaning": "servo position feedback",
            }
        )
        segments.append(
            {
                "name": "joint_speeds",
                "source": "sensor",
                "values": joints,
                "units": ["rad/s"] * len(joints),
                "meaning": "servo speed feedback",
            }
        )
    last_action = bool(env.get("last_action_observation", False))
    if last_action:
        segments.append(
            {
                "name": "last_action",
                "source": "gait",
                "values": action_semantics()["names"],
                "units": ["1"] * ACTION_DIM,
                "meaning": "the previous step's action as it reached the gait (after clipping and the action filter)",
            }
        )
    ranges = command_ranges(env)
    if ranges is not None:
        segments.append(
            {
                "name": "command",
                "source": "command",
                "values": list(COMMAND_NAMES),
                "units": list(COMMAND_UNITS),
                "ranges": [list(r) for r in ranges],
                "meaning": (
                    "the body-velocity command: forward and leftward speed, counter-clockwise yaw rate; "
                    "given to the controller (Controller.set_command), clipped to the trained ranges"
                ),
            }
        )
    low, high = observation_bounds(env["contact_sensing"], env["joint_observations"], last_action, ranges)
    size = sum(len(s["values"]) for s in segments)
    dim = observation_dim(env["contact_sensing"], env["joint_observations"], last_action, ranges is not None)
    if size != dim or size != low.size:
        raise UsageError(
            f"the environment's observation has {low.size} values but the export layout describes {size}: "
            f"update observation_layout in {__name__}"
        )
    return {
        "segments": segments,
        "low": low.tolist(),
        "high": high.tolist(),
        "saturation": "each value is clipped to [low, high], the sensors' full scale",
    }


def command_ranges(env: dict[str, Any]) -> tuple[tuple[float, float], ...] | None:
    """(low, high) of vx, vy, wz that an environment record (config.json's env) trained with; None
    for one without commands (the paper's scenarios, and every run made before steering)."""
    if not env.get("commands", False):
        return None
    config = env["command_config"]
    return tuple((float(config[f"{name}_range"][0]), float(config[f"{name}_range"][1])) for name in COMMAND_NAMES)


def action_semantics() -> dict[str, Any]:
    """The 14 action values and what the gait does with them (spotbench.gait.bezier)."""
    names = ["timing", "clearance"] + [f"{leg}_{axis}" for leg in robot.LEG_NAMES for axis in "xyz"]
    return {
        "dim": ACTION_DIM,
        "names": names,
        "clip": [-1.0, 1.0],
        "meaning": {
            "timing": "gait phase rate x (1 + timing_range * a)",
            "clearance": "swing height x (1 + clearance_range * a)",
            "residuals": "per-leg foot offset in body axes, residual_range * a (m), added to swing and stance",
        },
    }


def _verify(exported: MlpPolicy, original: Any, observation: dict[str, Any]) -> None:
    """The numpy policy against SB3's on observations drawn across the sensors' ranges."""
    rng = np.random.default_rng(0)
    low, high = np.array(observation["low"]), np.array(observation["high"])
    scale = np.minimum(high - low, 2.0)  # mostly the ranges a walking robot sees, some at full scale
    centre = 0.5 * (low + high)
    worst = 0.0
    for i in range(VERIFY_OBSERVATIONS):
        span = (high - low) if i % 8 == 0 else scale
        obs = np.clip(centre + (rng.random(low.size) - 0.5) * span, low, high).astype(np.float32)
        worst = max(worst, float(np.abs(exported(obs) - original(obs)).max()))
    if worst > VERIFY_TOLERANCE:
        raise UsageError(
            f"the exported policy differs from the model by {worst:.2g} (> {VERIFY_TOLERANCE}); nothing was written"
        )
