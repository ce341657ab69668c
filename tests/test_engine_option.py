"""`--engine` on walk, train, evaluate and study: a run records the engine it trained in and is
evaluated (and walked) in it unless told otherwise, a study's spec carries one engine for all its
runs, and everything recorded before there was a choice (study.json, config.json without an
engine) still means PyBullet and plans, trains and evaluates exactly as before."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from spotbench.cli import main
from spotbench.errors import UsageError
from spotbench.study.jobs import Job, execute_job
from spotbench.study.layout import load_spec
from spotbench.study.runner import check_spec, plan, run_study
from spotbench.study.spec import PRESETS, make_spec

pytest.importorskip("mujoco")

DOCS = Path(__file__).parent.parent / "docs"
TINY_ARS = ["--set", "n_delta=4", "--set", "n_top=2", "--steps", "800", "--horizon", "50", "--workers", "1"]


class Serial:
    """The study's jobs one after another in this process."""

    def run(self, jobs: Sequence[Job], on_done: Callable[[Job, str], None]) -> None:
        for job in jobs:
            on_done(job, execute_job(job))


def _cli(capsys, *args: str) -> str:
    assert main(list(args)) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("name", ["verdict-study", "budget-study", "steer-study"])
def test_each_committed_study_is_its_preset_so_that_the_same_command_resumes_it(name, tmp_path):
    """The budget and steer presets are derived from the verdict one: each must still be, field for
    field, the spec its committed study.json records, or `study --preset P --out docs/P-study` on
    another machine would refuse (or, worse, plan) another study."""
    record = json.loads((DOCS / name / "study.json").read_text())
    study = tmp_path / name
    study.mkdir()
    shutil.copy(DOCS / name / "study.json", study / "study.json")
    spec = load_spec(study)
    assert json.loads(json.dumps(spec.as_dict())) == record
    assert spec == PRESETS[spec.preset] and check_spec(PRESETS[spec.preset], study)


@pytest.mark.parametrize("name", ["quick-study", "verdict-study"])
def test_a_study_json_without_an_engine_is_pybullet_and_plans_the_same_jobs(name, tmp_path):
    record = json.loads((DOCS / name / "study.json").read_text())
    assert "engine" not in record
    study = tmp_path / name
    study.mkdir()
    shutil.copy(DOCS / name / "study.json", study / "study.json")  # the committed file, nothing else of it
    spec = load_spec(study)
    assert spec.engine == "pybullet"
    assert "engine" not in spec.as_dict()  # a PyBullet spec is recorded as before: no new key
    jobs = plan(spec, study)
    assert jobs == plan(make_spec(spec.preset, **{k: getattr(spec, k) for k in ("algos", "steps", "seeds")}), study)
    assert {job.engine for job in jobs} == {"pybullet"}


def test_a_mujoco_study_records_its_engine_and_trains_and_evaluates_every_run_in_it(tmp_path, monkeypatch):
    tiny = dict(
        algos=("ars",),
        terrains=("flat",),
        sensing=("contact",),
        seeds=1,
        steps=400,
        horizon=40,
        eval_points=2,
        curve_episodes=1,
        final_episodes=1,
        hyperparams={"ars": {"n_delta": 2, "n_top": 1}},
    )
    spec = make_spec("quick", engine="mujoco", **tiny)
    study = run_study(spec, tmp_path / "study", executor=Serial(), progress=False)
    assert json.loads((study / "study.json").read_text())["engine"] == "mujoco"
    assert load_spec(study) == spec
    run = study / "runs" / "ars" / "flat-contact" / "seed0"
    config = json.loads((run / "config.json").read_text())
    assert config["env"]["engine"] == "mujoco" and "mujoco" in config["versions"]
    reference = json.loads((study / "open-loop" / "flat-contact" / "config.json").read_text())
    assert reference["env"]["engine"] == "mujoco" and reference["fingerprint"]["env"] == config["fingerprint"]["env"]
    for folder in (run, study / "open-loop" / "flat-contact"):
        evals = sorted((folder / "eval").glob("*.json"))
        assert len(evals) == 3 and {json.loads(p.read_text())["engine"] for p in evals} == {"mujoco"}
    with pytest.raises(UsageError, match=r"different spec \(engine\)"):
        check_spec(make_spec("quick", **tiny), study)  # the same grid in PyBullet is another study
    from spotbench.report.build import write_report

    assert "; physics engine mujoco" in write_report(study).read_text()


def test_a_run_is_evaluated_and_walked_in_the_engine_it_trained_in_unless_told(tmp_path, capsys):
    run = tmp_path / "run"
    _cli(capsys, "train", "--algo", "ars", "--engine", "mujoco", *TINY_ARS, "--out", str(run), "--no-progress")
    config = json.loads((run / "config.json").read_text())
    assert config["env"]["engine"] == "mujoco" and "mujoco" in config["versions"]
    assert config["fingerprint"]["env"] != "fc97ad20a58beef9"  # PyBullet's (tests/test_mujoco.py)

    own = _cli(capsys, "evaluate", str(run), "--episodes", "2")
    assert "flat-contact-randomized in mujoco" in own
    assert json.loads((run / "eval" / "flat-contact-randomized.json").read_text())["engine"] == "mujoco"
    _cli(capsys, "evaluate", str(run), "--episodes", "2", "--engine", "pybullet")
    other = json.loads((run / "eval" / "pybullet" / "flat-contact-randomized.json").read_text())
    mujoco = json.loads((run / "eval" / "flat-contact-randomized.json").read_text())  # not replaced
    assert other["engine"] == "pybullet" and mujoco["engine"] == "mujoco"
    assert other["summary"]["return_mean"] != mujoco["summary"]["return_mean"]

    walk = ("walk", "--policy", str(run), "--episodes", "1", "--seconds", "0.5", "--json")
    assert json.loads(_cli(capsys, *walk))["engine"] == "mujoco"
    assert json.loads(_cli(capsys, *walk, "--engine", "pybullet"))["engine"] == "pybullet"
    assert json.loads(_cli(capsys, "walk", "--episodes", "1", "--seconds", "0.5", "--json"))["engine"] == "pybullet"

    # A run recorded before the env had an engine was trained in PyBullet, and is evaluated there.
    old = tmp_path / "old"
    shutil.copytree(run, old)
    del config["env"]["engine"]
    (old / "config.json").write_text(json.dumps(config))
    shutil.rmtree(old / "eval")
    _cli(capsys, "evaluate", str(old), "--episodes", "2")
    again = json.loads((old / "eval" / "flat-contact-randomized.json").read_text())
    assert again["engine"] == "pybullet" and again["summary"] == other["summary"]


def test_pybullet_chosen_by_name_is_the_environment_as_before(tmp_path):
    from spotbench.train.spec import TrainSpec

    named = TrainSpec.create("ppo", "flat-contact", 0, 800, env_overrides={"engine": "pybullet"})
    assert named.config == TrainSpec.create("ppo", "flat-contact", 0, 800).config


def test_an_unknown_engine_is_a_one_line_error(tmp_path, capsys):
    for args in (
        ["train", "--algo", "ars", "--engine", "ode", "--out", str(tmp_path / "r")],
        ["evaluate", str(tmp_path), "--engine", "ode"],
        ["study", "--engine", "ode", "--out", str(tmp_path / "s")],
        ["walk", "--engine", "ode"],
    ):
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "'ode'" in err, args
    assert not (tmp_path / "r").exists() and not (tmp_path / "s").exists()
