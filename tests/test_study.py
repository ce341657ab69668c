"""Study grid, executor, resume after a real kill, and the report (every figure and table)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from spotbench.cli import main
from spotbench.report.build import write_report
from spotbench.study.runner import run_study
from spotbench.study.spec import make_spec

TINY = {
    "algos": ("ars", "ppo"),
    "terrains": ("flat",),
    "sensing": ("contact",),
    "seeds": 2,
    "steps": 800,
    "horizon": 40,
    "eval_points": 2,
    "curve_episodes": 1,
    "final_episodes": 2,
    "hyperparams": {"ars": {"n_delta": 2, "n_top": 1}, "ppo": {"rollout_length": 256, "batch_size": 64}},
}


def test_tiny_study_end_to_end_has_every_figure_and_table(tmp_path):
    study = run_study(make_spec("quick", **TINY), tmp_path / "study", progress=False)
    for algo in ("ars", "ppo"):
        for seed in (0, 1):
            run = study / "runs" / algo / "flat-contact" / f"seed{seed}"
            assert json.loads((run / "status.json").read_text())["state"] == "finished"
            assert {p.name for p in (run / "eval").iterdir()} == {
                "flat-contact-randomized.json",
                "flat-contact-nominal.json",
                "rough-contact-randomized.json",
            }
    assert (study / "open-loop" / "flat-contact" / "eval" / "flat-contact-randomized.json").is_file()
    report = write_report(study)
    text = report.read_text()
    for fig in ("fig2_learning_curves.png", "fig3_slip_fall.png", "fig4_energy_smoothness.png", "fig5_terrain.png"):
        assert (report.parent / fig).stat().st_size > 10_000
        assert f"]({fig})" in text
    for heading in (
        "Learning curves",
        "Final performance",
        "Probability of improvement",
        "foot slip and falls",
        "Energy and smoothness",
        "Terrain and sensing",
        "claims beside ours",
    ):
        assert heading in text
    assert "800 env steps per run, 2 seeds, scenarios flat-contact" in text
    assert "| ARS |" in text and "| PPO |" in text and "| open-loop gait |" in text


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file() and p.name != ".lock"}


@pytest.mark.slow
def test_killed_study_reruns_to_completion_without_touching_finished_runs(tmp_path):
    study = tmp_path / "study"
    spec = dict(TINY, seeds=3, steps=1200)
    code = (
        "from spotbench.study.runner import run_study; from spotbench.study.spec import make_spec; "
        f"run_study(make_spec('quick', **{spec!r}), {str(study)!r}, progress=False)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.time() + 300
    finished: list[Path] = []
    while time.time() < deadline and not finished:
        time.sleep(0.5)
        finished = [p.parent for p in study.glob("runs/*/*/*/eval/rough-contact-randomized.json")]
    assert finished, "no run finished before the deadline"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    time.sleep(0.5)
    done = [p.parent.parent for p in study.glob("runs/*/*/*/eval/rough-contact-randomized.json")]
    before = {run: _files(run) for run in done}
    all_runs = list(study.glob("runs/*/*/*"))
    assert len(done) < 6 or len(all_runs) < 6, "the kill came too late to interrupt anything"
    run_study(make_spec("quick", **spec), study, progress=False)
    for run, files in before.items():
        assert _files(run) == files, f"{run} was rewritten"
    assert len(list(study.glob("runs/*/*/*/eval/rough-contact-randomized.json"))) == 6


@pytest.mark.parametrize(
    "args,needle",
    [
        (["study", "--preset", "huge", "--out", "x"], "--preset: invalid choice: 'huge'"),
        (["study", "--algos", "dqn", "--out", "x"], "--algos: invalid choice: 'dqn'"),
        (["study", "--seeds", "0", "--out", "x"], "--seeds: '0' is not a positive whole number"),
        (["study", "--terrains", "lava", "--out", "x"], "--terrains: invalid choice: 'lava'"),
        (["report", "nowhere"], "not a study directory"),
    ],
)
def test_bad_study_input_is_a_one_line_error(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "x").exists()


def test_a_study_directory_keeps_its_spec(tmp_path):
    spec = make_spec("quick", **dict(TINY, algos=("ppo",), seeds=1))
    run_study(spec, tmp_path / "s", progress=False)
    with pytest.raises(Exception, match="different spec"):
        run_study(make_spec("quick", **dict(TINY, algos=("ppo",), seeds=1, steps=900)), tmp_path / "s", progress=False)
