"""The `spotbench` command end to end, in real subprocesses."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from spotbench.envs.config import REWARD_TERMS


def _run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "spotbench.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def test_walk_json_and_gif(tmp_path):
    gif = tmp_path / "walk.gif"
    out = _run("walk", "--episodes", "2", "--seconds", "2", "--gif", str(gif), "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)  # stdout is pure JSON
    assert len(result["episodes"]) == 2 and result["falls"] == 0 and result["mean_distance"] > 0.1
    assert set(result["reward_terms"]) == set(REWARD_TERMS)
    assert gif.stat().st_size > 50_000 and gif.read_bytes()[:3] == b"GIF"


def test_walk_table_on_rough_terrain():
    out = _run("walk", "--terrain", "rough", "--episodes", "1", "--seconds", "1")
    assert out.returncode == 0 and "open-loop trot on rough terrain" in out.stdout and "mean distance" in out.stdout


def test_bench_json_reports_env_and_physics_rates():
    out = _run("bench", "--steps", "200", "--json")
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert [r["terrain"] for r in rows] == ["flat", "rough"]
    for r in rows:
        assert r["env_steps_per_s"] > 0 and 0.0 < r["physics_share"] < 1.0
        assert 0.0 < r["chip_share"] < 1.0 - r["physics_share"]
        assert r["real_time_factor"] == pytest.approx(r["env_steps_per_s"] * 0.02)
        assert r["physics_limit_steps_per_s"] > r["env_steps_per_s"]


def test_bad_flags_and_values_are_one_line_errors(tmp_path):
    for args in (["walk", "--bogus"], ["walk", "--episodes", "0"], ["walk", "--gif", str(tmp_path / "x.png")], ["fly"]):
        out = _run(*args)
        assert out.returncode == 2, args
        lines = [line for line in out.stderr.splitlines() if not line.startswith("pybullet build time")]
        assert len(lines) == 1 and lines[0].startswith("spotbench: error:"), (args, out.stderr)
    assert not (tmp_path / "x.png").exists()
