"""`spotbench sim2sim`: a policy (run, study run or export) and the open-loop gait in both engines
on the same held-out seeds, every metric per engine with its gap, computed by the code that `walk`
and `evaluate` use; the way back for a policy trained in MuJoCo; and one-line errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from spotbench.cli import main
from spotbench.evaluate.sim2sim import METRICS, sim2sim_path
from spotbench.seeds import SIM2SIM, block

pytest.importorskip("mujoco")


def _sim2sim(capsys, tmp_path: Path, *args: str) -> tuple[dict, str]:
    out = tmp_path / f"s2s-{len(list(tmp_path.iterdir()))}.json"
    assert main(["sim2sim", *args, "--episodes", "2", "--json", str(out)]) == 0
    return json.loads(out.read_text()), capsys.readouterr().out


def test_a_run_and_its_export_give_each_metric_in_both_engines_with_the_gap(tiny_runs, tmp_path, capsys):
    run, export = tiny_runs["ars"]
    result, table = _sim2sim(capsys, tmp_path, str(run))
    from_export, _ = _sim2sim(capsys, tmp_path, str(export), "--seconds", "1")  # an export alone: no run horizon
    assert result["summary"] == from_export["summary"]  # both walk through the same numpy controller
    assert (result["trained_in"], result["transferred_to"]) == ("pybullet", "mujoco")
    assert result["seeds"] == block(SIM2SIM, 2) and result["seconds"] == 1.0 and result["horizon"] == 50
    assert (result["terrain"], result["sensing"], result["randomize"]) == ("flat", "contact", True)
    for who in ("policy", "open_loop"):
        summary = result["summary"][who]
        assert set(summary) == {"pybullet", "mujoco"}
        assert summary["pybullet"] != summary["mujoco"]  # another engine, other numbers
        for metric in METRICS:
            g = result["gap"][who][metric]
            own, other = summary["pybullet"][metric], summary["mujoco"][metric]
            assert (g["own"], g["other"]) == (own, other)
            if math.isfinite(own) and math.isfinite(other):
                assert g["gap"] == pytest.approx(other - own)
                assert g["relative"] == (None if own == 0 else pytest.approx((other - own) / abs(own)))
        assert [len(result["episodes"][who][e]) for e in ("pybullet", "mujoco")] == [2, 2]
    # The same episodes `walk` gives, policy and open-loop gait, on those seeds in each engine.
    options = ["--seed", str(SIM2SIM), "--episodes", "2", "--seconds", "1", "--json"]
    for engine in ("pybullet", "mujoco"):
        assert main(["walk", "--policy", str(run), "--engine", engine, *options]) == 0
        walked = json.loads(capsys.readouterr().out)
        assert walked["mean_distance"] == result["summary"]["policy"][engine]["distance"]
        assert main(["walk", "--engine", engine, *options]) == 0
        gait = json.loads(capsys.readouterr().out)
        assert gait["mean_distance"] == result["summary"]["open_loop"][engine]["distance"]
    beats, summary = result["beats_open_loop"], result["summary"]
    assert beats["pybullet"]["gain"] == pytest.approx(
        summary["policy"]["pybullet"]["return_mean"] - summary["open_loop"]["pybullet"]["return_mean"]
    )
    assert result["survives"] is (None if not beats["pybullet"]["learned"] else beats["mujoco"]["learned"])
    assert "trained in pybullet, in pybullet and mujoco: 2 episodes of 1 s on flat terrain" in table
    assert "return" in table and "open-loop gait" in table and "transfer pybullet -> mujoco" in table


def test_a_policy_trained_in_mujoco_is_carried_to_pybullet(tmp_path):
    from spotbench.train.tiny import train_tiny

    run = train_tiny("ars", tmp_path / "run", env_overrides={"engine": "mujoco"})
    result = sim2sim_path(run, episodes=1, terrain="rough", seconds=0.5)
    assert (result["trained_in"], result["transferred_to"], result["terrain"]) == ("mujoco", "pybullet", "rough")
    assert result["gap"]["policy"]["return_mean"]["gap_se"] == math.inf  # one seed: no standard error
    assert result["survives"] is None  # nothing is "learned" on one seed


def test_bad_sim2sim_input_is_a_one_line_error(tmp_path, capsys):
    for args in (["sim2sim", str(tmp_path / "nothing")], ["sim2sim", str(tmp_path), "--episodes", "0"]):
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("spotbench: error:") and "\n" not in err, args


def test_a_studys_runs_get_their_sim2sim_results_once_and_the_report_their_transfer_gap(
    one_run_study, tiny_runs, tmp_path, capsys
):
    """A shareable study's run as it keeps it (config, status, curve, export; no pickle), and a run
    not finished: `sim2sim STUDY_DIR` writes RUN/eval/sim2sim.json for the first only, and a second
    call computes nothing."""
    from spotbench.report.build import write_report
    from spotbench.study.layout import run_dir

    study = one_run_study
    kept = run_dir(study, "ars", "flat-contact", 0)

    assert main(["sim2sim", str(study), "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "ars rough-no-contact seed 0: not finished, skipped" in out
    assert "ars flat-contact seed 0: return pybullet" in out and "1 sim2sim results written" in out
    path = kept / "eval" / "sim2sim.json"
    result = json.loads(path.read_text())
    assert result["path"] == "runs/ars/flat-contact/seed0" and result["seeds"] == block(SIM2SIM, 2)
    assert (result["terrain"], result["horizon"]) == ("flat", 50)
    trained = json.loads((kept / "config.json").read_text())["fingerprint"]["env"]
    assert result["fingerprint"]["env"] == trained  # computed by the code the run was trained with
    # the same numbers as for the run on its own
    alone = sim2sim_path(tiny_runs["ars"][0], episodes=2)
    assert result["summary"] == alone["summary"] and result["gap"] == alone["gap"]

    before = path.read_bytes()
    assert main(["sim2sim", str(study), "--episodes", "3"]) == 0
    assert "already has runs/ars/flat-contact/seed0/eval/sim2sim.json" in capsys.readouterr().out
    assert path.read_bytes() == before
    text = write_report(study).read_text()
    assert "## Transfer to another engine (sim-to-sim)" in text and "| ARS | flat-contact | 1 |" in text
    assert "Sim-to-sim results computed at" in text and f"have the runs' env fingerprint `{trained}`" in text

    assert main(["sim2sim", str(study), "--json", str(tmp_path / "x.json")]) == 2
    assert "give one run's directory instead" in capsys.readouterr().err
