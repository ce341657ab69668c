"""Trained models as plain policies (observation -> action), for evaluation and deployment."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from spotbench.envs.rollout import Policy
from spotbench.errors import UsageError
from spotbench.train.rundir import MODEL_FILE as MODEL_FILE
from spotbench.train.rundir import NORMALIZER_FILE as NORMALIZER_FILE


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    from sb3_contrib import ARS

    from spotbench.train.sac import SmoothSAC

    return {"ars": ARS, "sac": SmoothSAC, "ppo": PPO}[algo]


def policy_from_model(model: BaseAlgorithm, normalizer: VecNormalize | None = None) -> Policy:
    """Deterministic policy of a model; observations go through the normalizer's (frozen) filter
    first when the model was trained with one (ARS)."""

    def act(obs: np.ndarray) -> np.ndarray:
        x = normalizer.normalize_obs(obs) if normalizer is not None else obs
        action, _ = model.predict(x, deterministic=True)
        return action

    return act


def load_policy(run_dir: Path) -> Policy:
    """The final policy of a finished run directory."""
    model, normalizer, _ = load_model(run_dir)
    return policy_from_model(model, normalizer)


def save_policy(model: BaseAlgorithm, folder: Path) -> None:
    """The model and, where it trains with one, its observation filter into `folder`: what
    load_model reads back (a run's final policy, a checkpoint's, a milestone's)."""
    model.save(Path(folder) / MODEL_FILE)
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        normalizer.save(str(Path(folder) / NORMALIZER_FILE))


def load_model(run_dir: Path) -> tuple[BaseAlgorithm, VecNormalize | None, dict]:
    """The final model of a finished run directory, its observation filter (None without one)
    and its config.json."""
    config_path = run_dir / "config.json"
    model_path = run_dir / MODEL_FILE
    if not config_path.is_file() or not model_path.is_file():
        raise UsageError(f"{run_dir} is not a finished run directory (no config.json and {MODEL_FILE})")
    try:
        config = json.loads(config_path.read_text())
        model = algorithm_class(config["algo"]).load(model_path, device="cpu")
    except (ValueError, KeyError, TypeError, OSError, EOFError) as exc:
        raise UsageError(f"cannot load the model in {run_dir}: {exc}") from exc
    normalizer = None
    if (run_dir / NORMALIZER_FILE).is_file():
        try:
            normalizer = load_normalizer(run_dir / NORMALIZER_FILE)
        except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, ImportError, KeyError) as exc:
            raise UsageError(f"cannot load the observation filter {run_dir / NORMALIZER_FILE}: {exc!r}") from None
    return model, normalizer, config


def load_normalizer(path: Path) -> VecNormalize:
    """A saved observation filter, frozen (no more updates), without an environment."""
    with open(path, "rb") as f:
        normalizer = pickle.load(f)
    normalizer.training = False
    return normalizer
