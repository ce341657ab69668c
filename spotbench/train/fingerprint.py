"""What decides a run's results, recorded in its config.json so that a report compares only runs
made by the same code (DESIGN.md: "one code, or no verdict").

- `commit`: the git HEAD of the spotbench source tree and whether that tree (the package's own
  files, tracked or not ignored) differed from it; None outside a git checkout (an installed
  wheel, no git binary). It says where to look, not what ran: a dirty tree is any code.
- `fingerprint.env`: what the environment does, measured rather than declared: a short SHA-256
  of the observations, rewards, reward terms and ends of fixed seeded open-loop episodes on flat
  AND rough terrain with domain randomization on (ENV_STEPS control steps on each), in the run's
  own environment configuration with the scenario's own choices (terrain kind, contact sensing,
  randomization, horizon) set to the reference's, so that every scenario of one code shares it.
  A change to the simulator, servo model, sensors, terrain, randomization, gait or reward shows;
  the seed a run trains with, its output folder or the process it ran in do not. Computed once
  per process and configuration (about 0.5 s).
- `fingerprint.trainer`: a short SHA-256 of the algorithm, its resolved hyperparameters (asdict
  of its parameters, SAC's resolved precision included) and the versions of the libraries that
  compute the update (FINGERPRINT_LIBRARIES). What it cannot see is a change of the update code
  itself under unchanged parameters: the commit is there for that.

The run's torch device is recorded beside these (config.json's `device`) but is not part of the
fingerprint: CPU and GPU arithmetic differ in the last bits, not in what an algorithm does, while
a precision (float32 or bfloat16) is a hyperparameter and is.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from dataclasses import asdict, replace
from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.envs.config import EnvConfig

ENV_STEPS = 150
"""Control steps of the reference episodes on each terrain (3 s; 300 in all)."""
ENV_SEED = 12345
"""The reference episodes' first seed; an episode that ends early continues with the next."""
FINGERPRINT_TERRAINS = ("flat", "rough")
FINGERPRINT_LIBRARIES = ("torch", "numpy", "stable_baselines3", "sb3_contrib", "gymnasium", "pybullet")
DIGITS = 16
"""Hex digits kept of a SHA-256 (64 bits: no two codes collide by chance)."""

_DISTRIBUTIONS = {"stable_baselines3": "stable-baselines3", "sb3_contrib": "sb3-contrib"}


def _short(payload: bytes) -> str:
    return hashlib.sha256(payload).hexdigest()[:DIGITS]


def reference_configs(config: EnvConfig) -> list[EnvConfig]:
    """The run's environment with the scenario's own choices replaced by the reference's: contact
    sensing, randomized physics, each of FINGERPRINT_TERRAINS, ENV_STEPS-step episodes."""
    return [
        replace(
            config,
            terrain=replace(config.terrain, kind=kind),
            contact_sensing=True,
            randomize=True,
            horizon=ENV_STEPS,
        )
        for kind in FINGERPRINT_TERRAINS
    ]


def compute_env_fingerprint(config: EnvConfig | None = None) -> str:
    """The env fingerprint, computed now (env_fingerprint caches it)."""
    from spotbench.envs.rollout import open_loop_policy
    from spotbench.envs.spot_env import SpotMicroEnv

    digest = hashlib.sha256()
    for reference in reference_configs(config or EnvConfig()):
        env = SpotMicroEnv(config=reference)
        policy = open_loop_policy()
        try:
            seed, steps = ENV_SEED, 0
            obs, _ = env.reset(seed=seed)
            while steps < ENV_STEPS:
                obs, reward, terminated, truncated, info = env.step(policy(obs))
                steps += 1
                terms = info["reward_terms"]
                digest.update(np.asarray(obs, dtype=np.float64).tobytes())
                digest.update(np.asarray([reward, *(terms[k] for k in sorted(terms))], dtype=np.float64).tobytes())
                digest.update(bytes([terminated, truncated]))
                if terminated or truncated:
                    seed += 1
                    obs, _ = env.reset(seed=seed)
        finally:
            env.close()
    return digest.hexdigest()[:DIGITS]


_ENV_CACHE: dict[str, str] = {}


def env_fingerprint(config: EnvConfig | None = None) -> str:
    """The env fingerprint of `config` (the default environment when None), once per process and
    reference configuration."""
    config = config or EnvConfig()
    key = json.dumps([asdict(c) for c in reference_configs(config)], sort_keys=True, default=str)
    if key not in _ENV_CACHE:
        _ENV_CACHE[key] = compute_env_fingerprint(config)
    return _ENV_CACHE[key]


def library_versions() -> dict[str, str]:
    """The installed versions of FINGERPRINT_LIBRARIES ('absent' for one that is not installed)."""
    out = {}
    for name in FINGERPRINT_LIBRARIES:
        try:
            out[name] = version(_DISTRIBUTIONS.get(name, name))
        except PackageNotFoundError:
            out[name] = "absent"
    return out


def trainer_fingerprint(algo: str, params: Any) -> str:
    """The trainer fingerprint of `algo` with the resolved hyperparameters `params` (a dataclass)."""
    record = {"algo": algo, "hyperparams": asdict(params), "versions": library_versions()}
    return _short(json.dumps(record, sort_keys=True, default=str).encode())


PACKAGE = Path(__file__).resolve().parent.parent


@cache
def source_commit(package: Path = PACKAGE) -> dict[str, Any] | None:
    """{"sha": HEAD, "dirty": bool} of the git checkout holding the spotbench package (`package`,
    its folder), or None when the package is not tracked in one, or git is missing; never raises.
    Dirty: a file of the package differs from HEAD, or one git does not ignore is not in HEAD."""

    def git(*args: str) -> str:
        done = subprocess.run(
            ["git", "-C", str(package), *args], capture_output=True, text=True, timeout=20, check=True
        )
        return done.stdout.strip()

    try:
        git("ls-files", "--error-unmatch", "--", "__init__.py")  # the package is tracked here: our source tree
        sha = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--", str(package)) != ""
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    return {"sha": sha, "dirty": dirty}


def provenance(algo: str, params: Any, config: EnvConfig) -> dict[str, Any]:
    """config.json's `commit` and `fingerprint` for a run of `algo` with `params` in `config`."""
    return {
        "commit": source_commit(),
        "fingerprint": {"env": env_fingerprint(config), "trainer": trainer_fingerprint(algo, params)},
    }


def environment_provenance(config: EnvConfig) -> dict[str, Any]:
    """The same without a trainer: for the open-loop gait's config.json, and for an evaluation
    result (stress.json, sim2sim.json) computed after its run was trained, so that the report can
    tell one computed by other code from the runs it evaluates."""
    return {"commit": source_commit(), "fingerprint": {"env": env_fingerprint(config), "trainer": None}}
