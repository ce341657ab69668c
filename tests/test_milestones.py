"""Milestones (spotbench.train.milestones): a long run keeps the policy that a shorter run of the
same seed ends with, bit for bit, and trains exactly as a run without milestones; a study
evaluates and exports each milestone like a finished run. Tiny budgets, real environments."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from spotbench.errors import UsageError
from spotbench.study.jobs import Job, conditions_for, execute_job, is_done
from spotbench.study.share import is_exported
from spotbench.train.milestones import milestone_dir
from spotbench.train.policies import load_model
from spotbench.train.runner import train

# ARS: an update costs at most 2 x 4 directions x 50 steps = 400; PPO: rollouts of 256 steps.
SMALL = {
    "ars": ({"n_delta": 4, "n_top": 2}, 2000, 1000),
    "ppo": ({"rollout_length": 256, "batch_size": 128}, 1024, 512),
}


def _weights(run: Path) -> np.ndarray:
    model, normalizer, _ = load_model(run)
    parts = [p.detach().numpy().ravel() for p in model.policy.parameters()]
    if normalizer is not None:
        parts += [normalizer.obs_rms.mean, normalizer.obs_rms.var]
    return np.concatenate(parts)


def _train(algo: str, steps: int, out: Path, milestones: tuple[int, ...] = ()) -> Path:
    overrides, _, _ = SMALL[algo]
    return train(
        algo,
        "flat-contact",
        3,
        steps,
        out,
        workers=1,
        eval_every=steps // 2,
        eval_episodes=1,
        horizon=50,
        hyperparams=overrides,
        progress=False,
        milestones=milestones,
    )


@pytest.mark.parametrize("algo", ["ars", "ppo"])
def test_a_long_run_passes_through_the_short_runs_policy(algo, tmp_path):
    _, long, short = SMALL[algo]
    with_milestone = _train(algo, long, tmp_path / "long", (short,))
    without = _train(algo, long, tmp_path / "plain")
    alone = _train(algo, short, tmp_path / "short")
    kept = milestone_dir(with_milestone, short)
    assert np.array_equal(_weights(with_milestone), _weights(without))  # milestones change nothing
    assert np.array_equal(_weights(kept), _weights(alone))  # the short run's final policy, to the bit
    status, short_status = (json.loads((d / "status.json").read_text()) for d in (kept, alone))
    assert status["state"] == "finished" and status["env_steps"] == short_status["env_steps"]
    config = json.loads((kept / "config.json").read_text())
    assert config["total_steps"] == short and config["milestone_of"] == long


def test_milestones_outside_the_budget_are_refused(tmp_path):
    with pytest.raises(UsageError, match="milestones must lie between 0 and the budget"):
        _train("ppo", 1024, tmp_path / "r", (1024,))
    assert not (tmp_path / "r").exists()


def test_a_study_job_evaluates_and_exports_each_milestone(tmp_path):
    overrides, long, short = SMALL["ppo"]
    out = tmp_path / "study" / "runs" / "ppo" / "flat-contact" / "seed0"
    conditions = conditions_for("flat-contact", lambda terrain: 1)[:1]
    job = Job("ppo", "flat-contact", 0, out, long, 50, long // 2, 1, 1, conditions, overrides, shareable=True)
    job = Job(**{**job.__dict__, "milestones": (short,)})
    execute_job(job)
    kept = milestone_dir(out, short)
    assert is_done(job) and is_exported(out) and is_exported(kept)
    assert (kept / "eval" / "flat-contact-randomized.json").is_file()
    assert not list(out.rglob("*.zip")) and not list(out.rglob("*.pkl"))  # shareable: no pickle is kept
    source = json.loads((kept / "export" / "controller.json").read_text())["source"]
    assert source["run"] == f"runs/ppo/flat-contact/seed0/milestones/{short}" and source["env_steps"] == short
