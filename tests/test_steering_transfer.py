"""`spotbench sim2sim` and `spotbench stress` on a policy that takes a command (issue 41): its
tracking of named commands in both engines and at every stress level, beside the commanded
open-loop gait on the same seeds and commands, for a run and for a study; a paper policy's
results keep their shape; options that cannot apply are one-line errors. A real tiny steering
run (PPO, flat-no-contact-steer) and its export; no mocks."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from spotbench.cli import main
from spotbench.envs.rollout import open_loop_policy
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.evaluate.stress_families import FAMILY
from spotbench.evaluate.tracking import evaluate_tracking
from spotbench.evaluate.watch import load_walker
from spotbench.seeds import SIM2SIM, STRESS, block
from spotbench.steering import OPEN_LOOP_LABEL, TRACKING_COMMANDS
from spotbench.study.layout import open_loop_dir, run_dir
from spotbench.study.spec import make_spec
from spotbench.train.export import export_run
from spotbench.train.tiny import train_tiny

pytest.importorskip("mujoco")

STEER = "flat-no-contact-steer"
SECONDS = 3.0
"""Episodes of 3 s: 1 s of tracking after the 2 s of settling (the tiny run's own 1 s horizon ends
before its tracking starts)."""
COMMANDS = ("forward-fast", "turn-left")


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, tuple[Path, Path]]:
    """A tiny steering run (PPO) and a tiny paper run (ARS), each with its export."""
    root = tmp_path_factory.mktemp("steer-transfer")
    out = {}
    for algo, scenario in (("ppo", STEER), ("ars", "flat-contact")):
        run = train_tiny(algo, root / algo, scenario=scenario)
        out[algo] = (run, export_run(run, root / f"{algo}-export"))
    return out


def _kept(run: Path, export: Path, to: Path, horizon: int = 150) -> Path:
    """The run as a shareable study keeps it (config, status, curve, export; no pickle), its
    recorded horizon set to `horizon` steps so that episodes outlast the tracking's settling."""
    to.mkdir(parents=True)
    for name in ("status.json", "learning_curve.csv"):
        shutil.copy(run / name, to / name)
    config = json.loads((run / "config.json").read_text())
    config["env"]["horizon"] = horizon
    (to / "config.json").write_text(json.dumps(config))
    shutil.copytree(export, to / "export")
    return to


def _commanded_gait(source: Path, seeds: list[int], engine: str, family: str | None = None, level: float = 0.0):
    """The commanded open-loop gait's tracking, run here directly, in the steering policy's environment."""
    walker = load_walker(source)
    config = walker.env_config("flat", True, SECONDS, engine)
    if family is not None:
        config = FAMILY[family].config(config, level)
    env = SpotMicroEnv(config=config)
    try:
        return evaluate_tracking(env, open_loop_policy(), seeds, {name: TRACKING_COMMANDS[name] for name in COMMANDS})
    finally:
        env.close()


def test_sim2sim_tracks_a_steering_policy_in_both_engines_beside_the_commanded_gait(runs, tmp_path, capsys):
    run, _ = runs["ppo"]
    out = tmp_path / "s2s.json"
    args = ["sim2sim", str(run), "--episodes", "2", "--seconds", str(SECONDS), "--tracking-seeds", "2"]
    assert main([*args, "--commands", *COMMANDS, "--json", str(out)]) == 0
    table = capsys.readouterr().out
    result = json.loads(out.read_text())
    assert (result["trained_in"], result["transferred_to"]) == ("pybullet", "mujoco")
    assert {"summary", "gap", "beats_open_loop", "survives"} <= set(result)  # the usual result, beside
    t = result["tracking"]
    assert t["seeds"] == block(SIM2SIM, 2) and list(t["commands"]) == list(COMMANDS)
    assert t["reference"] == OPEN_LOOP_LABEL
    for who in ("policy", "open_loop"):
        for engine in ("pybullet", "mujoco"):
            episodes = t["episodes"][who][engine]
            assert [(e["command_name"], e["seed"]) for e in episodes] == [(c, s) for c in COMMANDS for s in t["seeds"]]
            assert all(math.isfinite(e["error"]) for e in episodes)
            assert t["summary"][who][engine]["episodes"] == 4
        g = t["gap"][who]["error"]
        assert g["gap"] == pytest.approx(g["other"] - g["own"]) and g["own"] != g["other"]  # another engine
        assert set(t["gap"][who]["commands"]) == set(COMMANDS)
    for engine in ("pybullet", "mujoco"):
        c = t["comparison"][engine]
        assert c["seeds"] == 2 and isinstance(c["tracks"], bool)
        side = "own" if engine == "pybullet" else "other"
        assert c["policy_error"] == pytest.approx(t["gap"]["policy"]["error"][side])
        # the commanded gait's numbers: its own tracking on those seeds and commands, in that engine
        gait = _commanded_gait(run, t["seeds"], engine)
        assert [e.error for e in gait] == [e["error"] for e in t["episodes"]["open_loop"][engine]]
    own_tracks, other_tracks = (t["comparison"][e]["tracks"] for e in ("pybullet", "mujoco"))
    assert t["survives"] is (other_tracks if own_tracks else None)
    assert "tracking error m/s" in table and "  turn-left" in table and "beside the commanded open-loop gait" in table
    assert "tracking transfer pybullet -> mujoco:" in table and "in mujoco: tracking error" in table


def test_stress_tracks_a_steering_policy_at_every_level_beside_the_commanded_gait(runs, tmp_path, capsys):
    kept = _kept(*runs["ppo"], tmp_path / "run")
    args = ["stress", str(kept), "--families", "engine", "payload", "--tracking-seeds", "2", "--workers", "1"]
    args += ["--commands", *COMMANDS]
    assert main([*args, "--dry-run"]) == 0
    assert "2 walkers (policies and open-loop gaits), 10 conditions, 40 episodes" in capsys.readouterr().out
    assert main(args) == 0
    table = capsys.readouterr().out
    result = json.loads((kept / "eval" / "stress.json").read_text())
    policy, gait = result["policy"], result["open_loop"]
    assert gait["policy"] == OPEN_LOOP_LABEL
    for record in (policy, gait):
        assert record["seeds"] == block(STRESS, 2) and list(record["commands"]) == list(COMMANDS)
        assert record["seconds"] == SECONDS and set(record["families"]) == {"engine", "payload"}
        nominal = record["nominal"]["tracking"]
        assert len(nominal["errors"]) == 4 and nominal["settled"] == 4 and nominal["error"] > 0
        for name, levels in (("engine", [1.0]), ("payload", [0.25, 0.5, 0.75])):
            rows = record["families"][name]["levels"]
            assert [r["level"] for r in rows] == levels
            for r in rows:
                assert len(r["returns"]) == len(r["falls"]) == len(r["tracking"]["errors"]) == 4
                assert r["fall_rate"] == pytest.approx(sum(r["falls"]) / 4)
                assert r["tracking"]["normalized_error"] == pytest.approx(r["tracking"]["error"] / nominal["error"])
                assert r["normalized_return"] == pytest.approx(r["return_mean"] / record["nominal"]["return_mean"])
        assert record["families"]["engine"]["levels"][0]["engine"] == "mujoco"
    # the commanded gait's numbers: its own tracking on those seeds and commands, nominal and perturbed
    direct = _commanded_gait(kept, block(STRESS, 2), "pybullet")
    assert [e.error for e in direct] == gait["nominal"]["tracking"]["errors"]
    heavy = _commanded_gait(kept, block(STRESS, 2), "pybullet", "payload", 0.75)
    assert [e.error for e in heavy] == gait["families"]["payload"]["levels"][-1]["tracking"]["errors"]
    assert "gait: error" in table and "payload on the body (kg): 0.75" in table and "normalized" in table
    assert "2 named commands (forward-fast, turn-left) x 2 seeds = 4 episodes of 3 s" in table


def test_a_steering_study_gets_tracking_in_its_sim2sim_and_stress_results(runs, tmp_path, capsys):
    study = tmp_path / "study"
    study.mkdir()
    spec = make_spec("steer", algos=("ppo",), seeds=1, horizon=150)
    (study / "study.json").write_text(json.dumps(spec.as_dict()))
    kept = _kept(*runs["ppo"], run_dir(study, "ppo", STEER, 0))

    assert main(["sim2sim", str(study), "--episodes", "1", "--tracking-seeds", "1", "--commands", "stop"]) == 0
    out = capsys.readouterr().out
    assert "ppo flat-no-contact-steer seed 0: return pybullet" in out and "tracking error pybullet" in out
    result = json.loads((kept / "eval" / "sim2sim.json").read_text())
    assert result["path"] == f"runs/ppo/{STEER}/seed0" and result["tracking"]["seeds"] == block(SIM2SIM, 1)
    assert list(result["tracking"]["commands"]) == ["stop"] and result["tracking"]["survives"] is None  # one seed

    stress = ["stress", str(study), "--families", "engine", "--tracking-seeds", "1", "--commands", "left"]
    assert main([*stress, "--workers", "1"]) == 0
    assert "2 stress results written" in capsys.readouterr().out
    policy = json.loads((kept / "eval" / "stress.json").read_text())["policy"]
    gait = json.loads((open_loop_dir(study, STEER) / "eval" / "stress.json").read_text())["open_loop"]
    for record in (policy, gait):
        assert record["commands"] == {"left": list(TRACKING_COMMANDS["left"])} and record["seeds"] == block(STRESS, 1)
        assert "normalized_error" in record["families"]["engine"]["levels"][0]["tracking"]
    assert main([*stress, "--workers", "1"]) == 0
    assert "already has" in capsys.readouterr().out

    # options no scenario of the study takes
    assert main(["stress", str(study), "--episodes", "3"]) == 2
    assert "--episodes: every scenario of the study" in capsys.readouterr().err


def test_a_paper_policys_sim2sim_and_stress_keep_their_shape(runs, tmp_path, capsys):
    run, _ = runs["ars"]
    out = tmp_path / "s2s.json"
    assert main(["sim2sim", str(run), "--episodes", "1", "--json", str(out)]) == 0
    assert "tracking" not in capsys.readouterr().out
    assert set(json.loads(out.read_text())) == {
        "path",
        "policy",
        "trained_in",
        "transferred_to",
        "terrain",
        "sensing",
        "randomize",
        "seconds",
        "horizon",
        "seeds",
        "summary",
        "gap",
        "beats_open_loop",
        "survives",
        "episodes",
        "fingerprint",
        "commit",
    }
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    assert main(["stress", str(copy), "--episodes", "1", "--families", "engine", "--workers", "1"]) == 0
    table = capsys.readouterr().out
    assert "speed" in table and "gait: normalized" in table and "tracking" not in table
    result = json.loads((copy / "eval" / "stress.json").read_text())
    for record in (result["policy"], result["open_loop"]):
        assert "commands" not in record and record["policy"] in ("open-loop gait", "ars flat-contact seed 0")
        (level,) = record["families"]["engine"]["levels"]
        assert set(level) == {
            "family",
            "level",
            "engine",
            "terrain",
            "perturbation",
            "return_mean",
            "fall_rate",
            "mean_forward_velocity",
            "distance",
            "returns",
            "falls",
            "normalized_return",
        }


def test_options_that_cannot_apply_are_one_line_errors(runs, tmp_path, capsys):
    steer, steer_export = runs["ppo"]
    paper, _ = runs["ars"]
    cases = [
        (["sim2sim", str(paper), "--tracking-seeds", "2"], "takes no command"),
        (["sim2sim", str(paper), "--commands", "left"], "takes no command"),
        (["stress", str(paper), "--commands", "left", "--dry-run"], "takes no command"),
        (["stress", str(steer_export), "--episodes", "3", "--dry-run"], "give --tracking-seeds"),
        (["stress", str(steer_export), "--commands", "sideways", "--dry-run"], "unknown command 'sideways'"),
        (["sim2sim", str(steer), "--seconds", "1"], "counts only after 2 s of settling"),
        (["stress", str(steer), "--dry-run"], "counts only after 2 s of settling"),  # its 1 s horizon
    ]
    for args, message in cases:
        assert main(args) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("spotbench: error:") and "\n" not in err and message in err, (args, err)
