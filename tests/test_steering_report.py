"""The report on a steering study (issue 41, report/steering.py): a real tiny study of the "steer"
preset, trained and tracked once by the study machinery itself (ARS and PPO x 3 seeds on
flat-no-contact-steer, 2 tracking seeds per named command), its section "Steering: walking where
it is told" recomputed from the tracking files, no paper claim judged on it, and the paper's
sections of a study beside steering runs the same as without them."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_report import make_study

from spotbench.cli import main
from spotbench.report.build import write_report
from spotbench.report.data import load_study, paper_part
from spotbench.report.markdown import fmt, fmt_estimate
from spotbench.report.stats import iqm, iqm_ci
from spotbench.report.steering import figure_name
from spotbench.steering import TRACKING_COMMANDS
from spotbench.study.runner import run_study
from spotbench.study.spec import make_spec

STEER = "flat-no-contact-steer"
ALGOS = ("ars", "ppo")
SEEDS = 3
TRACKING_SEEDS = 2
# A tracking episode scores its steps after SETTLE_S (2 s = 100 control steps): 150-step episodes
# leave 50 of them. ARS: an update costs at most 2 x 4 directions x 150 steps = 1,200; PPO: rollouts
# of 256 steps.
TINY_STEER = {
    "steps": 1500,
    "seeds": SEEDS,
    "horizon": 150,
    "eval_points": 2,
    "curve_episodes": 1,
    "algos": ALGOS,
    "tracking_seeds": TRACKING_SEEDS,
    "shareable": False,
    "hyperparams": {"ars": {"n_delta": 4, "n_top": 2}, "ppo": {"rollout_length": 256, "batch_size": 128}},
}
SECTION = "## Steering: walking where it is told"


def _report(study: Path) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "All-NaN slice" and the like are failures here
        return write_report(study).read_text()


@pytest.fixture(scope="module")
def steer_study(tmp_path_factory) -> Path:
    """The tiny steering study, trained, tracked and reported once."""
    study = run_study(make_spec("steer", **TINY_STEER), tmp_path_factory.mktemp("s") / "steer-study", progress=False)
    _report(study)
    return study


def _copy(study: Path, to: Path) -> Path:
    shutil.copytree(study, to, ignore=shutil.ignore_patterns("report"))
    return to


def _section(text: str, heading: str) -> str:
    return text.split(f"\n{heading}\n", 1)[1].split("\n## ", 1)[0]


def _table(section: str, heading: str) -> list[list[str]]:
    """The data rows of the first table after `heading` (a ### line) in the section, split into cells."""
    part = section.split(f"### {heading}\n", 1)[1].split("\n### ", 1)[0]
    lines = [line for line in part.splitlines() if line.startswith("|")][2:]
    return [[c.strip() for c in line.strip("|").split(" | ")] for line in lines]


def _tracking(folder: Path) -> dict:
    return json.loads((folder / "eval" / f"tracking-{STEER}-randomized.json").read_text())


def _runs(study: Path, algo: str) -> list[dict]:
    return [_tracking(study / "runs" / algo / STEER / f"seed{seed}") for seed in range(SEEDS)]


def _gait(study: Path) -> dict:
    return _tracking(study / "open-loop" / STEER)


def _error(record: dict, command: str | None = None) -> float:
    return float(np.mean([e["error"] for e in record["episodes"] if command in (None, e["command_name"])]))


def _estimate(values: list[float]) -> str:
    from spotbench.report.aggregate import Estimate

    return fmt_estimate(Estimate(iqm(values), *iqm_ci([values])))


def _tracks(run: dict, gait: dict) -> bool:
    """The paired test, written out: per-seed errors (means over the commands), the gait's minus
    the run's, above twice its standard error, with no more falls."""
    seeds = sorted({e["seed"] for e in gait["episodes"]})
    mine = [np.mean([e["error"] for e in run["episodes"] if e["seed"] == s]) for s in seeds]
    theirs = [np.mean([e["error"] for e in gait["episodes"] if e["seed"] == s]) for s in seeds]
    diff = np.array(theirs) - np.array(mine)
    falls = sum(e["fall"] for e in run["episodes"]) <= sum(e["fall"] for e in gait["episodes"])
    return bool(diff.mean() > 2 * diff.std(ddof=1) / math.sqrt(len(diff)) and falls)


def test_the_study_tracks_every_policy_on_the_seeds_it_was_told(steer_study):
    assert json.loads((steer_study / "study.json").read_text())["tracking_seeds"] == TRACKING_SEEDS
    assert "tracking_seeds" not in make_spec("steer").as_dict()  # the default is not written
    for record in [_gait(steer_study), *(r for a in ALGOS for r in _runs(steer_study, a))]:
        assert len(record["seeds"]) == TRACKING_SEEDS
        assert len(record["episodes"]) == TRACKING_SEEDS * len(TRACKING_COMMANDS)
        assert all(math.isfinite(e["error"]) for e in record["episodes"])
    assert not list((steer_study / "runs").glob(f"*/{STEER}/seed*/eval/{STEER}-*.json"))  # no eq. 5 evaluation


def test_the_section_has_a_row_per_algorithm_and_per_command_and_draws_the_paths(steer_study):
    text = (steer_study / "report" / "report.md").read_text()
    section = _section(text, SECTION)
    errors = _table(section, f"{STEER}: tracking error per algorithm")
    assert [r[0] for r in errors] == ["ARS", "PPO", "commanded gait"]
    for heading in ("tracking error per command (m/s)", "achieved velocity per command (vx m/s, vy m/s, wz rad/s)"):
        rows = _table(section, f"{STEER}: {heading}")
        assert [r[0] for r in rows] == list(TRACKING_COMMANDS)
        assert all(len(r) == 5 for r in rows)  # command, commanded, the gait, ARS, PPO
    assert [r[0] for r in _table(section, f"{STEER}: drift after the episode")] == ["ARS", "PPO", "commanded gait"]
    assert [r[0] for r in _table(section, f"{STEER}: probability of improvement (lower tracking error)")] == [
        "ARS",
        "PPO",
    ]
    figure = steer_study / "report" / figure_name(STEER)
    assert figure.stat().st_size > 10_000 and f"]({figure_name(STEER)})" in section
    assert "no data" not in section


def test_the_sections_numbers_are_those_of_the_tracking_files(steer_study):
    section = _section((steer_study / "report" / "report.md").read_text(), SECTION)
    gait = _gait(steer_study)
    errors = {r[0]: r for r in _table(section, f"{STEER}: tracking error per algorithm")}
    per_command = {r[0]: r for r in _table(section, f"{STEER}: tracking error per command (m/s)")}
    achieved = {r[0]: r for r in _table(section, f"{STEER}: achieved velocity per command (vx m/s, vy m/s, wz rad/s)")}
    drifts = {r[0]: r for r in _table(section, f"{STEER}: drift after the episode")}
    assert errors["commanded gait"][2] == fmt(gait["summary"]["error"])  # the file's own summary
    assert errors["commanded gait"][5] == f"{gait['summary']['falls']} of {len(gait['episodes'])}"
    for column, algo in enumerate(ALGOS, start=3):
        runs = _runs(steer_study, algo)
        row = errors[algo.upper()]
        assert row[1] == str(SEEDS)
        assert row[2] == _estimate([r["summary"]["error"] for r in runs])
        assert row[2] == _estimate([_error(r) for r in runs])  # the summary's error is the episodes' mean
        assert row[3] == _estimate([_error(gait) - _error(r) for r in runs])
        assert row[4] == f"{sum(_tracks(r, gait) for r in runs)} of {SEEDS}"
        assert row[5] == f"{sum(r['summary']['falls'] for r in runs)} of {SEEDS * len(gait['episodes'])}"
        for name in TRACKING_COMMANDS:
            assert per_command[name][2] == fmt(gait["summary"]["commands"][name]["error"])
            assert per_command[name][column] == _estimate([r["summary"]["commands"][name]["error"] for r in runs])
            means = [[r["summary"]["commands"][name][f"mean_{v}"] for r in runs] for v in ("vx", "vy", "wz")]
            assert [float(x) for x in achieved[name][column].split(", ")] == pytest.approx(
                [iqm(m) for m in means], abs=0.0051
            )
        position = [float(np.mean([e["drift"] for e in r["episodes"]])) for r in runs]
        heading = [float(np.mean([abs(e["heading_drift"]) for e in r["episodes"]])) for r in runs]
        assert drifts[algo.upper()][1:] == [_estimate(position), _estimate(heading)]
    for name, command in TRACKING_COMMANDS.items():
        assert [float(x) for x in achieved[name][1].split(", ")] == pytest.approx(command)
    improvement = {r[0]: r for r in _table(section, f"{STEER}: probability of improvement (lower tracking error)")}
    ars, ppo = ([_error(r) for r in _runs(steer_study, a)] for a in ALGOS)
    lower = np.mean([(a < b) + 0.5 * (a == b) for a in ars for b in ppo])  # P(ARS's error lower than PPO's)
    assert improvement["ARS"][2].startswith(f"{lower:.2f} [") and improvement["PPO"][1].startswith(f"{1 - lower:.2f} [")
    below = np.mean([e < _error(gait) for e in ars])
    assert improvement["ARS"][3].startswith(f"{below:.2f} [")


def test_the_paths_figure_shows_each_algorithms_median_error_run_on_the_first_tracking_seed(steer_study):
    section = _section((steer_study / "report" / "report.md").read_text(), SECTION)
    first = _gait(steer_study)["seeds"][0]
    medians = []
    for algo in ALGOS:
        errors = sorted((_error(r), seed) for seed, r in enumerate(_runs(steer_study, algo)))
        medians.append(f"{algo.upper()} seed {errors[(SEEDS - 1) // 2][1]}")
    assert f"on the first tracking seed ({first})" in section
    assert f"median-error run ({', '.join(medians)})" in section


def test_a_steering_study_judges_no_paper_claim_and_says_why(steer_study):
    text = (steer_study / "report" / "report.md").read_text()
    summary = _section(text, "## Summary")
    assert "No claim of the paper is judged here: every scenario of this study (flat-no-contact-steer) is a " in summary
    assert "not on eq. 5's return" in summary
    rows = [line.split(" | ") for line in summary.splitlines() if line.startswith("|")][2:]
    assert [r[1] for r in rows] == ["ARS", "PPO"]
    for absent in (
        "## The paper's claims beside ours",
        "## Final performance",
        "## Per seed",
        "## Probability of improvement (return",
        "## Stability",
        "## Energy and smoothness",
        "## Terrain and sensing",
        "ARS reaches the highest final return",
    ):
        assert absent not in text
    for kept in ("## Set-up", "## One code", "## Learning curves", "## Budget", "## What it cost", SECTION):
        assert kept in text
    assert "tracking evaluation: 10 named commands x 2 seeds" in text
    assert "| open-loop gait | 1 |" in _section(text, "## One code: commits and fingerprints")
    assert "(the claims table says which)" not in text
    assert (steer_study / "report" / "fig2_learning_curves.png").stat().st_size > 10_000


def test_runs_without_tracking_are_no_data_and_named(steer_study, tmp_path):
    study = _copy(steer_study, tmp_path / "study")
    (study / "runs" / "ppo" / STEER / "seed1" / "eval" / f"tracking-{STEER}-randomized.json").unlink()
    (study / "runs" / "ars" / STEER / "seed2" / "status.json").write_text('{"state": "running"}')
    text = _report(study)
    section = _section(text, SECTION)
    errors = {r[0]: r for r in _table(section, f"{STEER}: tracking error per algorithm")}
    assert errors["ARS"][1] == "2" and errors["ARS"][4].endswith("of 2") and errors["PPO"][1] == "2"
    assert "No data (no tracking evaluation there yet): tracking of PPO seed 1 in flat-no-contact-steer" in section
    assert "Missing (not finished) runs, left out: ars flat-no-contact-steer seed 2." in text

    (study / "open-loop" / STEER / "eval" / f"tracking-{STEER}-randomized.json").unlink()
    section = _section(_report(study), SECTION)
    errors = {r[0]: r for r in _table(section, f"{STEER}: tracking error per algorithm")}
    assert errors["commanded gait"][2] == "no data" and errors["ARS"][3] == "no data"
    assert errors["ARS"][4] == "no data"
    assert "tracking of the commanded gait in flat-no-contact-steer" in section
    assert (study / "report" / figure_name(STEER)).is_file()  # the runs' paths, without the gait's


def test_a_corrupt_tracking_file_is_a_one_line_error_naming_it(steer_study, tmp_path, capsys):
    study = _copy(steer_study, tmp_path / "study")
    bad = study / "runs" / "ars" / STEER / "seed0" / "eval" / f"tracking-{STEER}-randomized.json"
    record = json.loads(bad.read_text())
    record["episodes"][3]["error"] = "small"
    bad.write_text(json.dumps(record))
    assert main(["report", str(study)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "corrupt tracking file" in err[0] and str(bad) in err[0], err
    assert not (study / "report" / "report.md").exists()


def test_the_paper_sections_of_a_study_beside_steering_runs_are_those_without_them(steer_study, tmp_path):
    def between(text: str, start: str, end: str) -> str:
        return text.split(start, 1)[1].split(end, 1)[0]

    alone = make_study(tmp_path / "alone")
    mixed = make_study(tmp_path / "mixed")
    spec = json.loads((mixed / "study.json").read_text())
    spec.update(sensing=["contact", "no-contact"], scenario_list=["flat-contact", STEER], tracking_seeds=TRACKING_SEEDS)
    (mixed / "study.json").write_text(json.dumps(spec))
    for algo in ALGOS:
        for seed in range(SEEDS):
            part = Path("runs") / algo / STEER / f"seed{seed}"
            shutil.copytree(steer_study / part, mixed / part)
    shutil.copytree(steer_study / "open-loop" / STEER, mixed / "open-loop" / STEER)
    assert paper_part(load_study(mixed)).scenarios == ["flat-contact"]  # type: ignore[union-attr]
    data = load_study(alone)
    assert paper_part(data) is data  # a study without steering is read as it always was
    text_alone, text_mixed = _report(alone), _report(mixed)
    claims = "\n## The paper's claims beside ours"
    paper_sections = between(text_alone, "\n## Final performance", claims)
    assert between(text_mixed, "\n## Final performance", f"\n{SECTION}") == paper_sections
    assert text_mixed.split(claims, 1)[1] == text_alone.split(claims, 1)[1]  # the same claims table
    summary = _section(text_mixed, "## Summary")
    assert _section(text_alone, "## Summary").strip() in summary  # the same verdicts
    assert "The steering scenarios (flat-no-contact-steer) are judged on how well they walk" in summary
    assert SECTION in text_mixed and SECTION not in text_alone
    assert "| SAC | 0 | no data |" in _section(text_mixed, SECTION)  # the spec's SAC runs no steering seed


def test_a_steering_report_imports_neither_torch_nor_pybullet(steer_study, tmp_path):
    study = _copy(steer_study, tmp_path / "study")
    code = (
        "import sys; from spotbench.cli import main; rc = main(['report', sys.argv[1]]);"
        "print(rc, sorted(m for m in ('torch', 'stable_baselines3', 'sb3_contrib', 'pybullet') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code, str(study)], capture_output=True, text=True, timeout=300)
    assert out.stdout.split("\n")[-2] == "0 []", out.stdout + out.stderr
    assert SECTION in (study / "report" / "report.md").read_text()
