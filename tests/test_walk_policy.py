"""Watching a trained policy: `spotbench walk --policy` with a run directory or its export (the
two walk identically), every walk option with it, PyBullet's window refused with one line where
there is no display, and the GIFs of the report's strip of gaits."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from spotbench.cli import main
from spotbench.evaluate.watch import GIF_FRAME_STRIDE, load_walker, policy_gif
from spotbench.report.data import Provenance, RunData, StudyData, own_condition
from spotbench.report.gaits import gait_strip
from spotbench.report.policies import policies_section
from spotbench.study.layout import run_dir
from spotbench.study.spec import make_spec


def _walk(capsys, *args: str) -> dict:
    assert main(["walk", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _same_walk(a: dict, b: dict) -> None:
    for key in ("episodes", "mean_distance", "mean_forward_velocity", "falls", "reward_terms", "policy"):
        assert a[key] == b[key], key


@pytest.mark.parametrize("algo", ["ars", "ppo"])
def test_a_run_and_its_export_walk_identically_on_the_same_seed(algo, tiny_runs, capsys):
    run, export = tiny_runs[algo]
    options = ("--episodes", "2", "--seconds", "1.5", "--seed", "11", "--terrain", "rough")
    from_run = _walk(capsys, "--policy", str(run), *options)
    from_export = _walk(capsys, "--policy", str(export), *options)
    _same_walk(from_run, from_export)
    assert from_run["policy"] == f"{algo} flat-contact seed 0" and from_run["policy_path"] == str(run)
    assert [e["seed"] for e in from_run["episodes"]] == [11, 12] and from_run["terrain"] == "rough"
    assert all(len(e["reward_terms"]) and math.isfinite(e["return"]) for e in from_run["episodes"])
    # the policy is what walks: not the open-loop gait on the same seeds
    gait = _walk(capsys, *options)
    assert gait["policy"] == "open-loop gait"
    assert [e["return"] for e in gait["episodes"]] != [e["return"] for e in from_run["episodes"]]


def test_a_policy_walks_with_every_walk_option(tiny_runs, tmp_path, capsys):
    _, export = tiny_runs["ars"]
    gif = tmp_path / "ars.gif"
    nominal = _walk(
        capsys, "--policy", str(export), "--episodes", "1", "--seconds", "1", "--nominal", "--gif", str(gif)
    )
    assert nominal["randomize"] is False and nominal["gif"] == str(gif) and nominal["seconds"] == 1.0
    frames = iio.imread(gif, index=None)
    assert frames.shape[0] == 50 // GIF_FRAME_STRIDE and frames.shape[-1] == 3 and frames.std() > 0
    again = _walk(capsys, "--policy", str(export), "--episodes", "1", "--seconds", "1", "--nominal")
    _same_walk(again, nominal)  # filming does not change the walk
    assert main(["walk", "--policy", str(export), "--episodes", "1", "--seconds", "1"]) == 0
    table = capsys.readouterr().out
    assert table.startswith(f"policy ars flat-contact seed 0 ({export}) on flat terrain, 1 s episodes")


def test_a_study_run_walks_from_the_export_it_keeps(tiny_runs, tmp_path, capsys):
    """A shareable study keeps RUN/export and deletes the pickles: the run directory still walks."""
    run, export = tiny_runs["ars"]
    pruned = tmp_path / "seed0"
    pruned.mkdir()
    shutil.copy(run / "config.json", pruned / "config.json")
    shutil.copytree(export, pruned / "export")
    options = ("--episodes", "1", "--seconds", "1")
    _same_walk(_walk(capsys, "--policy", str(pruned), *options), _walk(capsys, "--policy", str(export), *options))


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda tmp: tmp / "missing", "no such directory"),
        (lambda tmp: tmp, "neither an export (controller.json) nor a run directory"),
    ],
)
def test_what_is_not_a_policy_is_a_one_line_error(make, needle, tmp_path, capsys):
    assert main(["walk", "--policy", str(make(tmp_path)), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err


def test_gui_without_a_display_is_a_one_line_error(monkeypatch, tmp_path, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    assert main(["walk", "--gui", "--episodes", "1", "--seconds", "0.2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--gui needs a display and DISPLAY is not set" in err.replace(",", ""), err
    # A display that is set but not there: PyBullet would end the process; spotbench asks X first.
    monkeypatch.setenv("DISPLAY", ":97")
    assert main(["walk", "--gui", "--episodes", "1", "--seconds", "0.2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--gui" in err and "use --gif" in err, err
    assert main(["walk", "--gui", "--gif", str(tmp_path / "x.gif")]) == 2
    assert "choose one" in capsys.readouterr().err


def test_policy_gif_of_a_policy_and_of_the_open_loop_gait(tiny_runs, tmp_path):
    run, _ = tiny_runs["ppo"]
    frames = {}
    for name, policy in (("open-loop", None), ("ppo", run)):
        path = policy_gif(tmp_path / f"{name}.gif", policy, seed=4, terrain="flat", seconds=0.6)
        frames[name] = iio.imread(path, index=None)
        assert frames[name].shape[0] == 30 // GIF_FRAME_STRIDE
    assert not np.array_equal(frames["open-loop"][-1], frames["ppo"][-1])
    assert load_walker(None).label == "open-loop gait"


def _study_data(study: Path, tiny_runs, with_exports: bool) -> StudyData:
    """A study's data as the report reads it: ARS and PPO finished in flat-contact, seed 1 the
    better of ARS's two; exports in RUN/export as a shareable study keeps them."""
    spec = make_spec("verdict", algos=("ars", "ppo"), seeds=2, horizon=40)
    data = StudyData(study, spec)
    condition = own_condition("flat-contact")
    for algo, seed, value in (("ars", 0, 1.0), ("ars", 1, 2.0), ("ppo", 0, 3.0)):
        data.runs[(algo, "flat-contact", seed)] = RunData([], {condition: {"return_mean": value}}, Provenance())
        if with_exports:
            shutil.copytree(tiny_runs[algo][1], run_dir(study, algo, "flat-contact", seed) / "export")
    return data


def test_the_report_strip_shows_the_open_loop_gait_beside_each_algorithms_best_run(tiny_runs, tmp_path):
    out = tmp_path / "study" / "report"
    assert gait_strip(_study_data(tmp_path / "bare", tiny_runs, with_exports=False), out) == []
    assert not out.exists(), "a study without exports got a strip"

    data = _study_data(tmp_path / "study", tiny_runs, with_exports=True)
    text = "\n".join(gait_strip(data, out))
    assert "## Gaits" in text and "0.8 s episode on evaluation seed" in text
    assert "| open-loop gait | ARS seed 1 (return 2.0) | PPO seed 0 (return 3.0) |" in text
    for name in ("flat-contact-open-loop", "flat-contact-ars", "flat-contact-ppo"):
        assert f"(gaits/{name}.gif)" in text
        assert iio.imread(out / "gaits" / f"{name}.gif", index=None).shape[0] == 40 // GIF_FRAME_STRIDE
    assert "rough-no-contact" not in text  # no run there: no strip
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "gaits").glob("*.gif")}
    assert "\n".join(gait_strip(data, out)) == text  # the same policies: nothing rendered again
    assert {p.name: p.stat().st_mtime_ns for p in (out / "gaits").glob("*.gif")} == stamps


def test_the_reports_policy_table_lists_every_export_beside_the_gait_and_marks_the_best(tiny_runs, tmp_path):
    assert policies_section(_study_data(tmp_path / "bare", tiny_runs, with_exports=False), tmp_path) == []
    study = tmp_path / "study"
    data = _study_data(study, tiny_runs, with_exports=True)
    data.runs[("ppo", "flat-contact", 0)].evals[own_condition("flat-contact")]["fall_rate"] = 0.25
    data.open_loop["flat-contact"] = {own_condition("flat-contact"): {"return_mean": 0.5}}
    rows = [line for line in policies_section(data, tmp_path) if line.startswith("| `")]
    episodes = data.spec.final_episodes_on("flat")
    assert rows == [
        f"| `{study}/runs/ars/flat-contact/seed0` | ARS seed 0 | flat-contact | 1.0 ({episodes} episodes) "
        "| 0.5 | no data |",
        f"| `{study}/runs/ars/flat-contact/seed1` **(best)** | ARS seed 1 | flat-contact | 2.0 ({episodes} episodes) "
        "| 0.5 | no data |",
        f"| `{study}/runs/ppo/flat-contact/seed0` **(best)** | PPO seed 0 | flat-contact | 3.0 ({episodes} episodes) "
        "| 0.5 | 25% |",
    ]
