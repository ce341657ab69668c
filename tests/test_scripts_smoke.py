"""Every script in benchmarks/ and scripts/ runs: each in its smoke mode (a few hundred steps, its
files in a temporary folder), as `python SCRIPT --smoke`, so that none breaks unnoticed after a
refactor. A script added without a case here fails the first test. Timings mean nothing here."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SMOKE = {
    "benchmarks/command_envelope.py": ["--smoke"],
    "benchmarks/cpu_agreement.py": ["--smoke"],
    "benchmarks/deploy_step.py": ["--smoke"],
    "benchmarks/engines_agree.py": ["--smoke"],
    "benchmarks/env_throughput_against.py": ["--smoke"],
    "benchmarks/sac_speed.py": ["--smoke"],
    "benchmarks/training_bits.py": ["--smoke"],
    "benchmarks/training_speed.py": ["--smoke"],
    "scripts/ablation.py": ["--algo", "ppo", "--smoke"],
    "scripts/budget_passes_through.py": ["--smoke"],
    "scripts/exploration_noise.py": ["--smoke"],
    "scripts/learning_check.py": ["--smoke"],
    "scripts/noisy_bus.py": ["--smoke"],
    "scripts/readme_verdict.py": ["--smoke"],
    "scripts/sac_diagnostics.py": ["--smoke"],
    "scripts/stress_pilot.py": ["--smoke"],
}
SLOW = {"benchmarks/sac_speed.py", "scripts/readme_verdict.py"}
"""Over ~20 s on a busy 2-core machine."""


def test_every_script_has_a_smoke_case():
    scripts = sorted(
        str(p.relative_to(ROOT)) for folder in ("benchmarks", "scripts") for p in (ROOT / folder).glob("*.py")
    )
    assert scripts == sorted(SMOKE), "a script without a smoke case here (or a case without its script)"


@pytest.mark.parametrize("script", [pytest.param(s, marks=pytest.mark.slow) if s in SLOW else s for s in SMOKE])
def test_script_runs_in_its_smoke_mode(script, tmp_path):
    done = subprocess.run(
        [sys.executable, str(ROOT / script), *SMOKE[script]],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, f"{script}:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    assert done.stdout.strip(), f"{script} printed nothing"
    assert not list(tmp_path.iterdir()), f"{script} --smoke wrote into the working directory"
