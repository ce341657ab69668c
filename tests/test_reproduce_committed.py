"""The committed verdict study reproduces on this machine, whatever its x86 CPU (issue #30):

- the open-loop gait's evaluations to the bit: the environment's arithmetic is the same on every
  x86 CPU (spotbench.fused; tests/test_fingerprint.py runs it on an AVX2 CPU's kernels);
- a policy's evaluation through the numpy controller (its export, as the robot runs it) to within
  RETURN_TOLERANCE: the study evaluated it in PyTorch in float32, the controller computes in
  float64, and the closed loop carries that difference through 500 steps (measured here, ARS
  flat-contact seed 4's first episodes: 7e-5 at most).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spotbench.envs.config import env_config_for
from spotbench.envs.rollout import evaluate_policy, open_loop_policy
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.evaluate.watch import load_walker
from spotbench.seeds import STUDY, block

STUDY_DIR = Path(__file__).parent.parent / "docs" / "verdict-study"
EPISODES = 3
RETURN_TOLERANCE = 0.01
"""Return units (of about 285): a hundred times the largest difference measured."""


def _replay(source: Path, condition: str, policy) -> tuple[list[dict], list[dict]]:  # noqa: ANN001
    """The first EPISODES episodes of a committed evaluation, and the same episodes run now."""
    committed = json.loads((source / "eval" / f"{condition}.json").read_text())
    scenario = condition.rsplit("-", 1)[0]
    env = SpotMicroEnv(config=env_config_for(scenario, committed["horizon"]))
    try:
        now = evaluate_policy(env, policy, block(STUDY, EPISODES))
    finally:
        env.close()
    return committed["episodes"][:EPISODES], [json.loads(json.dumps(e.as_dict())) for e in now]


@pytest.mark.parametrize("scenario", ["flat-contact", "rough-no-contact"])
def test_the_open_loop_gaits_committed_evaluations_reproduce_to_the_bit(scenario):
    committed, now = _replay(STUDY_DIR / "open-loop" / scenario, f"{scenario}-randomized", open_loop_policy())
    assert now == committed


def test_a_committed_policy_reproduces_its_evaluation_through_the_numpy_controller():
    run = STUDY_DIR / "runs" / "ars" / "flat-contact" / "seed4"
    committed, now = _replay(run, "flat-contact-randomized", load_walker(run).policy)
    assert [e["steps"] for e in now] == [e["steps"] for e in committed]
    for mine, theirs in zip(now, committed):
        assert mine["episode_return"] == pytest.approx(theirs["episode_return"], abs=RETURN_TOLERANCE)
