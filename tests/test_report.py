"""The report on study directories written here by hand, file by file, in the layout that
`spotbench study` leaves (study/layout.py, train/rundir.py, evaluate/evaluator.py): its sections,
numbers and units, the claims' verdicts, non-finite metrics, bad files, and what it imports."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from spotbench.cli import main
from spotbench.errors import UsageError
from spotbench.report.build import write_report
from spotbench.report.claims import CLAIMS, claim_row, verdict
from spotbench.report.data import load_study
from spotbench.report.markdown import fmt

ALGOS = ("ars", "sac", "ppo")
CONDITIONS = ("flat-contact-randomized", "flat-contact-nominal", "rough-contact-randomized")
RETURNS = {"ars": 35.0, "sac": 10.0, "ppo": 20.0}


def _summary(algo: str, seed: int, condition: str) -> dict[str, float]:
    """Plausible numbers of the sizes a real study gives (smoothness ~1e5, energy ~1e-2)."""
    base = RETURNS.get(algo, 30.0) - (40.0 if condition.startswith("rough") else 0.0)
    return {
        "episodes": 5,
        "return_mean": base + seed,
        "return_std": 2.0,
        "fall_rate": 0.2 if algo == "sac" else 0.0,
        "mean_forward_velocity": 0.2 + 0.01 * seed,
        "distance": 2.0,
        "energy": 0.0 if algo == "open-loop" else 0.01 + 0.001 * seed,
        "mech_energy": 54.0 + seed,
        "cost_of_transport": 2.5 + 0.1 * seed,
        "smoothness": 119_100.0 + 1000 * seed,
        "posture": 0.09,
        "slip": {"sac": 0.05, "ars": 0.07}.get(algo, 0.09) + 0.001 * seed,
        "survival_time": 4.0,
    }


def _write_eval(folder: Path, condition: str, summary: dict[str, float]) -> None:
    terrain, sensing, physics = condition.split("-", 1)[0], "contact", condition.rsplit("-", 1)[1]
    record = {
        "policy": folder.name,
        "terrain": terrain,
        "sensing": sensing,
        "randomize": physics == "randomized",
        "horizon": 200,
        "summary": summary,
        "episodes": [],
    }
    (folder / "eval").mkdir(parents=True, exist_ok=True)
    (folder / "eval" / f"{condition}.json").write_text(json.dumps(record, indent=2))


COMMIT = {"sha": "0123456789abcdef0123456789abcdef01234567", "dirty": False}


def one_code(algo: str, seed: int) -> dict | None:
    """What config.json records of a run made by one code (train/fingerprint.py's keys)."""
    return {"commit": COMMIT, "fingerprint": {"env": "e" * 16, "trainer": None if algo == "open-loop" else algo * 5}}


def _curve(algo: str, seed: int) -> list[float]:
    return [RETURNS[algo] * k / 3 + seed for k in range(1, 4)]


def make_study(
    root: Path, seeds: int = 3, summary=_summary, provenance=one_code, curve=_curve, spec_changes=None
) -> Path:
    """A finished flat-contact study of ARS, SAC and PPO: study.json, timing.json, every run's
    config.json (its commit and fingerprints from `provenance`; none when it gives None), status,
    learning curve and evaluations, and the open-loop gait's evaluations."""
    spec = {
        "preset": "quick",
        "algos": list(ALGOS),
        "terrains": ["flat"],
        "sensing": ["contact"],
        "seeds": seeds,
        "steps": 30_000,
        "horizon": 200,
        "eval_points": 3,
        "curve_episodes": 3,
        "final_episodes": 5,
        "workers": 1,
        "hyperparams": {},
        **(spec_changes or {}),
    }
    root.mkdir(parents=True)
    (root / "study.json").write_text(json.dumps(spec, indent=2))
    stretches = [{"wall_s": 1000.0, "cores": 2}, {"wall_s": 409.9, "cores": 16}]  # a study in two stretches
    (root / "timing.json").write_text(json.dumps({"sessions": stretches}))
    for condition in CONDITIONS:
        _write_eval(root / "open-loop" / "flat-contact", condition, _summary("open-loop", 0, condition))
    if provenance("open-loop", 0) is not None:
        record = {"algo": "open-loop", "scenario": "flat-contact", **provenance("open-loop", 0)}
        (root / "open-loop" / "flat-contact" / "config.json").write_text(json.dumps(record))
    for algo in ALGOS:
        for seed in range(seeds):
            run = root / "runs" / algo / "flat-contact" / f"seed{seed}"
            run.mkdir(parents=True)
            (run / "status.json").write_text(json.dumps({"state": "finished", "env_steps": 30_000, "wall_s": 300.0}))
            if provenance(algo, seed) is not None:
                record = {"algo": algo, "scenario": "flat-contact", "seed": seed, **provenance(algo, seed)}
                (run / "config.json").write_text(json.dumps(record))
            rows = ["env_steps,wall_s,return_mean,return_std,distance_mean,fall_rate,baseline_return"]
            rows += [f"{k * 10_000},{k * 100.0},{v},1.5,1.0,0,29.7" for k, v in enumerate(curve(algo, seed), start=1)]
            (run / "learning_curve.csv").write_text("\n".join(rows) + "\n")
            for condition in CONDITIONS:
                values = summary(algo, seed, condition)
                if values is not None:
                    _write_eval(run, condition, values)
    return root


def _final_row(text: str, policy: str) -> str:
    """The policy's row of the first final-performance table."""
    section = text.split("## Final performance", 1)[1]
    return next(line for line in section.splitlines() if line.startswith(f"| {policy} |"))


def _report(study: Path) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "All-NaN slice" and the like are failures here
        return write_report(study).read_text()


def test_report_has_every_section_with_units_and_numbers_for_people(tmp_path):
    text = _report(make_study(tmp_path / "study"))
    report = tmp_path / "study" / "report"
    figs = ("fig2_learning_curves.png", "fig3_slip_fall.png", "fig4_energy_smoothness.png", "fig5_terrain.png")
    for fig in (*figs, "fig_seeds.png"):
        assert (report / fig).stat().st_size > 10_000 and f"]({fig})" in text
    for heading in (
        "Set-up",
        "One code: commits and fingerprints",
        "Learning curves",
        "Budget: still improving",
        "Per seed",
        "Final performance",
        "Probability of improvement",
        "foot slip and falls",
        "Energy and smoothness",
        "Terrain and sensing",
        "claims beside ours",
    ):
        assert f"## {heading}" in text or heading in text
    assert text.count("30,000 env steps per run, 3 seeds") == 1  # the preset is said once
    for table in re.findall(r"(?:^\|.*\n)+", text, flags=re.M):  # cells never split: |roll| is escaped
        counts = {len(re.findall(r"(?<!\\)\|", row)) for row in table.splitlines()}
        assert len(counts) == 1, table
    assert "e+0" not in text and "e-0" not in text
    assert "| ARS | 36.0 [35.0, 37.0] |" in text  # return IQM [CI] of 35, 36, 37
    assert "120,000 [119,000, 121,000]" in text  # smoothness, not 1.201e+05
    for unit in (
        "(m/s)",
        "(fraction of episodes)",
        "(J per episode)",
        "(Σ eq. 5 reward per episode)",
        "rad²/s⁴",
        "dimensionless",
    ):
        assert unit in text
    for claim in CLAIMS:
        assert claim.text in text
    assert (
        "- Wall time of the study: 23.5 min on 2 to 16 cores, over the 2 sessions that recorded themselves in "
        "timing.json (a session killed outright records nothing)." in text
    )


def test_a_session_recorded_without_its_cores_still_counts(tmp_path):
    study = make_study(tmp_path / "study", seeds=1)
    (study / "timing.json").write_text(json.dumps({"sessions": [{"wall_s": 60.0}, {"wall_s": 30.0, "cores": 4}]}))
    assert load_study(study).sessions == [(60.0, None), (30.0, 4)]


def test_the_cost_section_sums_each_runs_recorded_wall_time_by_its_cores_and_names_its_cpu(tmp_path):
    def with_workers(algo, seed):
        return {**one_code(algo, seed), "workers": 4}

    study = make_study(tmp_path / "study", provenance=with_workers)
    amd = {"model": "AMD EPYC", "flags": ["avx2", "fma", "avx512f", "avx512_bf16"]}
    # SAC's seed 2 keeps make_study's 300 s and records no CPU; seed 1 its vendor too, as runs do from now on
    for seed, wall_s, cpu in ((0, 200.0, amd), (1, 7200.0, amd | {"vendor": "AuthenticAMD"})):
        status = {"state": "finished", "env_steps": 30_000, "wall_s": wall_s, "cpu": cpu}
        (study / "runs" / "sac" / "flat-contact" / f"seed{seed}" / "status.json").write_text(json.dumps(status))
    text = _report(study)
    section = text.split("## What it cost: training wall time", 1)[1].split("\n## ", 1)[0]
    assert "| ARS | flat-contact | 3 | 5 min (5 min) | 1.00 |" in section  # 3 x 300 s x 4 workers; no range
    assert "| SAC | flat-contact | 3 | 5 min (3 min to 2.0 h) | 2.14 |" in section  # 7700 s on one core
    assert "| all | all scenarios | 9 | 5 min (3 min to 2.0 h) | 4.14 |" in section
    assert "| open-loop gait | all scenarios | — | no training | 0 |" in section
    assert (
        "The CPU that finished each run: AMD EPYC (AVX-512, native bfloat16): 1 run; AMD EPYC (AuthenticAMD, "
        "AVX-512, native bfloat16): 1 run; not recorded (made before spotbench recorded it): 7 runs." in section
    )
    (study / "runs" / "ppo" / "flat-contact" / "seed0" / "config.json").unlink()  # its cores are unknown now
    section = _report(study).split("## What it cost", 1)[1].split("\n## ", 1)[0]
    assert "| PPO | flat-contact | 3 | 5 min (5 min) | no data |" in section  # no partial sum read as the whole
    assert "| all | all scenarios | 9 | 5 min (3 min to 2.0 h) | no data |" in section


def test_infinite_cost_of_transport_is_ranked_not_dropped(tmp_path):
    def standing_sac(algo, seed, condition):
        s = _summary(algo, seed, condition)
        if algo == "sac" and seed < 2:
            s["cost_of_transport"] = float("inf")  # the evaluator's value for no forward progress
        return s

    text = _report(make_study(tmp_path / "study", summary=standing_sac))
    sac_row = _final_row(text, "SAC")
    assert "| ∞ [2.70, ∞] |" in sac_row  # IQM of (inf, inf, 2.7) over 3 runs trims nothing
    assert "no data" not in sac_row


def test_a_metric_without_data_is_named_in_words(tmp_path):
    def old_ppo(algo, seed, condition):
        s = _summary(algo, seed, condition)
        if algo == "ppo":
            del s["mech_energy"]
        return s

    text = _report(make_study(tmp_path / "study", summary=old_ppo))
    assert "mech. energy of PPO in flat-contact" in text
    assert "no data" in _final_row(text, "PPO")


@pytest.mark.parametrize(
    "value,text",
    [
        (119_100.0, "119,000"),
        (0.0664, "0.0664"),
        (35.64, "35.6"),
        (9.996, "10.0"),
        (-269.4, "-269"),
        (0.0, "0"),
        (1.5e-9, "1.50e-09"),
        (float("inf"), "∞"),
        (float("-inf"), "−∞"),
        (float("nan"), "no data"),
    ],
)
def test_numbers_are_formatted_for_people(value, text):
    assert fmt(value) == text


@pytest.mark.parametrize(
    "intervals,runs,expected",
    [
        ([(0.6, 0.9), (0.55, 1.0)], 5, "supported"),
        ([(0.6, 0.9), (0.1, 0.45)], 5, "contradicted"),
        ([(0.6, 0.9), (0.4, 0.8)], 5, "not resolved at this budget and seed count"),
        ([(1.0, 1.0), (0.9, 1.0)], 2, "not resolved: 2 runs per cell (our data point the same direction as the paper)"),
        ([(0.0, 0.0), (0.9, 1.0)], 2, "not resolved: 2 runs per cell (our data point the opposite direction)"),
        ([(0.3, 0.9)], 2, "not resolved: 2 runs per cell"),
        ([(0.3, 0.9)], 1, "not resolved: 1 run per cell"),
        ([(float("nan"), float("nan"))], 5, "no data"),
        ([], 5, "no data"),
    ],
)
def test_verdict_logic(intervals, runs, expected):
    assert verdict(intervals, runs) == expected


def test_claims_are_judged_in_the_right_direction(tmp_path):
    data = load_study(make_study(tmp_path / "five", seeds=5))
    final_return, slip, rough = CLAIMS[0], CLAIMS[1], CLAIMS[5]
    assert claim_row(data, final_return).verdict == "supported"  # ARS 35+ against 10 and 20
    assert claim_row(data, slip).verdict == "supported"  # lower is better: SAC's 0.05 beats 0.07 and 0.09
    row = claim_row(data, rough)  # no rough training: flat-trained policies on rough terrain
    assert "flat-trained policies evaluated on rough terrain" in row.claim and row.verdict == "contradicted"
    assert "IQM return (Σ eq. 5 reward per episode): ARS -3.00, SAC -28.0, PPO -18.0" in row.ours


def test_the_summary_comes_first_and_gives_the_claims_tables_verdicts(tmp_path):
    study = make_study(tmp_path / "five", seeds=5)
    shutil.rmtree(study / "runs" / "sac" / "flat-contact" / "seed4")  # one cell short of its seeds
    text = _report(study)
    assert text.index("## Summary") < text.index("## Set-up") < text.index("## The paper's claims beside ours")
    summary = text.split("## Summary\n", 1)[1].split("\n## ", 1)[0]
    assert "Verdicts at 30,000 env steps per run (the paper trained for 4,000,000), 4 to 5 runs per cell" in summary
    assert f"trained at commit `{COMMIT['sha'][:10]}`, one code (env fingerprint `{'e' * 16}`)" in summary
    assert "![learning curves](fig2_learning_curves.png)" in summary  # the figure its section draws
    assert "fig_robustness_heatmap.png" not in summary  # no stress results: no heat map
    claims = text.split("## The paper's claims beside ours", 1)[1]
    full = [line.split(" | ") for line in claims.splitlines() if line.startswith("| ") and "---" not in line][1:]
    short = [line.split(" | ") for line in summary.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert len(short) == len(CLAIMS) == len(full)
    for brief, whole in zip(short, full):
        assert brief[:2] == whole[:2]  # the claim and the paper's numbers
        assert whole[2].startswith(brief[2]) and "P(" not in brief[2]  # our IQMs, without the probabilities
        assert brief[3].rstrip(" |") == whole[3]  # the same verdict
    assert short[0][3].startswith("supported")


def test_the_summary_names_an_algorithm_that_stopped_short_of_the_budget(tmp_path):
    def curve(algo, seed):  # ARS's curves end at 20,000 of the 30,000 steps, the others' at 30,000
        return _curve(algo, seed)[: 2 if algo == "ars" else 3]

    summary = _report(make_study(tmp_path / "study", curve=curve)).split("## Summary\n", 1)[1].split("\n## ", 1)[0]
    assert (
        "Verdicts at 30,000 env steps per run (the paper trained for 4,000,000; ARS used 20,000, see *Budget* for "
        "why), 3 runs per cell" in summary
    )


def test_convergence_is_compared_over_the_evaluation_points_every_run_reached(tmp_path):
    study = make_study(tmp_path / "study")  # curves evaluated at 10,000, 20,000 and 30,000 env steps
    for seed in range(3):  # ARS's runs stop short, at 25,000: their last point is off the others' grid
        csv = study / "runs" / "ars" / "flat-contact" / f"seed{seed}" / "learning_curve.csv"
        csv.write_text(csv.read_text().replace("\n30000,", "\n25000,"))
    data = load_study(study)
    assert data.steps_used("flat-contact", "ars") == [25_000] * 3
    assert data.curve_end("flat-contact") == 20_000  # the last point every run has
    for algo in ALGOS:  # each run's mean over its first two points, never its third
        scores = data.seed_curve_scores(algo, "flat-contact")
        assert [seed for seed, _ in scores] == [0, 1, 2]
        assert [v for _, v in scores] == pytest.approx([sum(_curve(algo, seed)[:2]) / 2 for seed in range(3)])


def test_the_per_seed_section_leaves_out_the_claims_the_study_cannot_test(tmp_path):
    text = _report(make_study(tmp_path / "study", spec_changes={"algos": ["sac", "ppo"]}))
    per_seed = text.split("## Per seed", 1)[1].split("\n## ", 1)[0]
    assert "### SAC has the lowest foot slip in all scenarios" in per_seed
    assert "### ARS" not in per_seed  # no ARS in the study: its claims are "not in this study"


def test_a_claim_in_all_scenarios_is_judged_in_each_and_one_loss_contradicts_it(tmp_path):
    study = make_study(tmp_path / "study", spec_changes={"terrains": ["flat", "rough"]})
    for folder in [study / "open-loop", *(study / "runs" / algo for algo in ALGOS)]:
        shutil.copytree(folder / "flat-contact", folder / "rough-contact")
    for seed in range(3):  # on rough ground SAC slips most (0.2 against ARS's 0.07 and PPO's 0.09)
        path = study / "runs" / "sac" / "rough-contact" / f"seed{seed}" / "eval" / "rough-contact-randomized.json"
        record = json.loads(path.read_text())
        record["summary"]["slip"] = 0.2
        path.write_text(json.dumps(record))
    data = load_study(study)
    slip = claim_row(data, CLAIMS[1])  # "SAC has the lowest foot slip in all scenarios"
    assert slip.verdict.startswith("contradicted")  # pooled, SAC's win on flat would cancel its loss on rough
    assert slip.probabilities == (
        "P(SAC better than ARS) in flat-contact = 1.00 [1.00, 1.00]",
        "P(SAC better than ARS) in rough-contact = 0.00 [0.00, 0.00]",
        "P(SAC better than PPO) in flat-contact = 1.00 [1.00, 1.00]",
        "P(SAC better than PPO) in rough-contact = 0.00 [0.00, 0.00]",
    )
    energy = claim_row(data, CLAIMS[3])  # "ARS uses the least energy": one number over the scenarios
    assert [p.split(" = ")[0] for p in energy.probabilities] == ["P(ARS better than SAC)", "P(ARS better than PPO)"]


def test_report_imports_neither_torch_nor_pybullet(tmp_path):
    study = make_study(tmp_path / "study", seeds=2)
    code = (
        "import sys; from spotbench.cli import main; rc = main(['report', sys.argv[1]]);"
        "print(rc, sorted(m for m in ('torch', 'stable_baselines3', 'sb3_contrib', 'pybullet') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code, str(study)], capture_output=True, text=True, timeout=300)
    assert out.stdout.split("\n")[-2] == "0 []", out.stdout + out.stderr
    assert "pybullet build time" not in out.stderr and "Warning" not in out.stderr


def _rewrite(relative: str, text: str):
    def change(study: Path) -> None:
        (study / relative).write_text(text)

    return change


SEED0 = "runs/ars/flat-contact/seed0"


@pytest.mark.parametrize(
    "change,needle",
    [
        (_rewrite("timing.json", '{"sessions": [{"wall_s": 1'), "corrupt file"),
        (_rewrite("timing.json", "[1, 2]"), "expected an object"),
        (_rewrite("timing.json", '{"sessions": [{"cores": 2}]}'), "numeric 'wall_s'"),
        (
            _rewrite(
                f"{SEED0}/learning_curve.csv",
                "env_steps,wall_s,return_mean,return_std,distance_mean,fall_rate,baseline_return\n",
            ),
            "no learning-curve point",
        ),
        (_rewrite(f"{SEED0}/learning_curve.csv", ""), "no learning-curve point"),
        (lambda study: (study / SEED0 / "learning_curve.csv").unlink(), "no learning-curve point"),
        (_rewrite(f"{SEED0}/learning_curve.csv", "a,b\n1,2\n"), "is not a learning curve"),
        (
            _rewrite(
                f"{SEED0}/learning_curve.csv",
                "env_steps,wall_s,return_mean,return_std,distance_mean,fall_rate,baseline_return\n1,2,x,4,5,6,7\n",
            ),
            "corrupt file",
        ),
        (_rewrite("study.json", ""), "empty file"),
        (_rewrite("study.json", '{"algo": "ars", "scenario": "flat-contact"}'), "is not a study spec"),
        (
            _rewrite(
                "study.json",
                json.dumps(
                    {
                        "preset": "q",
                        "algos": ["dqn"],
                        "terrains": ["flat"],
                        "sensing": ["contact"],
                        "seeds": 2,
                        "steps": 1,
                        "horizon": 1,
                        "eval_points": 1,
                        "curve_episodes": 1,
                        "final_episodes": 1,
                    }
                ),
            ),
            "unknown algos",
        ),
        (_rewrite(f"{SEED0}/eval/flat-contact-randomized.json", '{"hello": 1}'), "has no 'summary'"),
        (_rewrite(f"{SEED0}/eval/flat-contact-randomized.json", '{"summary": '), "corrupt file"),
        (_rewrite(f"{SEED0}/eval/flat-contact-randomized.json", '{"summary": {"slip": "fast"}}'), "not a number"),
        (
            lambda study: (study / "open-loop/flat-contact/eval/flat-contact-nominal.json").write_bytes(b"\xff\xfe"),
            "not UTF-8",
        ),
        (lambda study: [(p / "status.json").unlink() for p in study.glob("runs/*/*/*")], "no finished runs"),
        (_rewrite(f"{SEED0}/status.json", '{"state": "finished", "wall_s": "long"}'), "'wall_s' must be a number"),
    ],
)
def test_bad_study_files_are_one_line_errors_naming_the_file(tmp_path, capsys, change, needle):
    study = make_study(tmp_path / "study", seeds=2)
    change(study)
    assert main(["report", str(study)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spotbench: error:") and needle in err[0], err
    assert str(study) in err[0]
    assert not (study / "report" / "report.md").exists()


@pytest.mark.parametrize("target", ["nowhere", "a-file"])
def test_report_on_something_that_is_not_a_study(tmp_path, capsys, target):
    (tmp_path / "a-file").write_text("hello")
    assert main(["report", str(tmp_path / target)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a study directory" in err[0]


def test_foreign_files_beside_the_study_are_ignored(tmp_path):
    study = make_study(tmp_path / "study", seeds=2)
    (study / "notes.json").write_text("not json")
    (study / SEED0 / "eval" / "my-analysis.json").write_text("[]")
    assert "## Set-up" in _report(study)


def test_a_run_below_the_open_loop_gait_is_called_a_budget_too_small_in_words():
    from spotbench.report.aggregate import Estimate
    from spotbench.report.build import against_open_loop

    below = against_open_loop("sac", Estimate(-50.0, -80.0, -20.0), 30.0, 30_000)
    assert "too few" in below and "SAC" in below and "30,000" in below
    assert "improves" in against_open_loop("ars", Estimate(50.0, 40.0, 60.0), 30.0, 30_000)
    assert "not distinguishable" in against_open_loop("ppo", Estimate(31.0, 20.0, 45.0), 30.0, 30_000)


# --- one code, budget, outliers ---------------------------------------------------------------
def _other_trainer_for_sac_seed_1(algo, seed):
    record = one_code(algo, seed)
    if (algo, seed) == ("sac", 1):
        record["fingerprint"]["trainer"] = "another-trainer1"
    return record


def _other_env_for_ppo_seed_2(algo, seed):
    record = one_code(algo, seed)
    if (algo, seed) == ("ppo", 2):
        record["fingerprint"]["env"] = "f" * 16
    return record


@pytest.mark.parametrize(
    "provenance,reason,account",
    [
        (
            _other_trainer_for_sac_seed_1,
            "the runs of SAC have 2 different trainer fingerprints",
            "The runs of SAC do NOT share one trainer fingerprint: "
            "`sacsacsacsacsac`: SAC flat-contact seeds 0, 2, 3, 4; `another-trainer1`: SAC flat-contact seed 1.",
        ),
        (
            _other_env_for_ppo_seed_2,
            "the runs have 2 different env fingerprints",
            "The runs do NOT share one env fingerprint: `eeeeeeeeeeeeeeee`: ARS flat-contact seeds 0, 1, 2, 3, 4; "
            "open-loop gait flat-contact; PPO flat-contact seeds 0, 1, 3, 4; SAC flat-contact seeds 0, 1, 2, 3, 4; "
            "`ffffffffffffffff`: PPO flat-contact seed 2.",
        ),
        (
            lambda algo, seed: None,  # a study made before runs recorded their code
            "ARS flat-contact seeds 0, 1, 2, 3, 4; PPO flat-contact seeds 0, 1, 2, 3, 4; "
            "SAC flat-contact seeds 0, 1, 2, 3, 4 record no env fingerprint",
            "Without an env fingerprint (made before spotbench recorded one):",
        ),
    ],
)
def test_runs_of_another_code_get_no_verdict(tmp_path, provenance, reason, account):
    study = make_study(tmp_path / "study", seeds=5, provenance=provenance)
    data = load_study(study)
    for claim in CLAIMS:
        assert claim_row(data, claim).verdict == f"no verdict: not one code ({reason})"
    text = _report(study)
    assert account in text
    assert f"Not one code ({reason}): comparisons across those runs get no verdict." in text


def test_one_code_is_said_and_commits_are_listed_without_blocking_verdicts(tmp_path):
    def two_commits(algo, seed):
        record = one_code(algo, seed)
        if algo == "ppo":
            record["commit"] = {"sha": "fedcba9876543210fedcba9876543210fedcba98", "dirty": True}
        return record

    study = make_study(tmp_path / "study", seeds=5, provenance=two_commits)
    text = _report(study)
    assert "All 15 runs share one env fingerprint (`eeeeeeeeeeeeeeee`)" in text
    assert "| PPO | 5 | `eeeeeeeeeeeeeeee` | `ppoppoppoppoppo` | `fedcba9876` with uncommitted changes |" in text
    assert "| ARS | 5 | `eeeeeeeeeeeeeeee` | `arsarsarsarsars` | `0123456789` |" in text
    assert "| open-loop gait | 1 | `eeeeeeeeeeeeeeee` | — (no training) | `0123456789` |" in text
    assert claim_row(load_study(study), CLAIMS[0]).verdict == "supported"


def test_the_budget_says_which_algorithms_were_still_improving(tmp_path):
    def curve(algo, seed):
        noise = 0.3 * (-1) ** seed
        return {
            "ars": [35.0, 35.0 + noise, 35.0 - noise],  # flat: levelled off
            "sac": [0.0, 10.0, 20.0 + noise],  # +10 at the end, in every seed
            "ppo": [30.0, 30.0, 20.0 + noise],  # -10
        }[algo]

    study = make_study(tmp_path / "study", seeds=5, curve=curve, spec_changes={"steps": 300_000})
    text = _report(study)
    assert (
        "at this study's budget, 300,000 env steps per run (ARS used 30,000, SAC used 30,000, PPO used 30,000, see "
        "*Budget* for why), not the paper's 4,000,000 (7.5 % of it)" in text  # the test's curves end at 30 k
    )
    assert "| ARS | flat-contact | 5 |" in text and "| levelled off |" in text
    assert "| SAC | flat-contact | 5 | 30,000 | 10.1 ± 0.294 | still improving |" in text  # the curves end at 30 k
    assert "| PPO | flat-contact | 5 |" in text and "| declining |" in text
    row = claim_row(load_study(study), CLAIMS[0])
    assert row.budget == "could change: SAC still improving (flat-contact), PPO declining (flat-contact)"


def test_a_verdict_that_one_outlying_seed_decides_says_so(tmp_path):
    returns = {"ars": [2, 4, 5, 0, 7], "sac": [3, 6, 10, 12, 13], "ppo": [1, 8, 9, 11, 14]}

    def summary(algo, seed, condition):
        s = _summary(algo, seed, condition)
        if algo in returns and condition == "flat-contact-randomized":
            s["return_mean"] = float(returns[algo][seed])
        return s

    data = load_study(make_study(tmp_path / "study", seeds=5, summary=summary))
    assert claim_row(data, CLAIMS[0]).verdict == (
        "contradicted; decided by ARS seed 3 (flat-contact): without it, not resolved at this budget and seed count"
    )
    assert claim_row(data, CLAIMS[1]).verdict == "supported"  # slip: SAC lowest in every seed, whichever is dropped


def test_every_table_has_the_open_loop_gait_and_every_seed_is_shown(tmp_path):
    text = _report(make_study(tmp_path / "study", seeds=5))
    tables = re.findall(r"(?:^\|.*\n)+", text, flags=re.M)
    # summary, one code, budget, cost, final performance, per seed (returns, then one per claim), improvement,
    # energy, claims
    assert len(tables) == 9 + len(CLAIMS)
    for table in tables:
        assert "open-loop gait" in table, table
    assert "| ARS | flat-contact | 35.0 | 36.0 | 37.0 | 38.0 | 39.0 |" in text  # the per-seed table
    assert "| open-loop gait | flat-contact | 30.0 | 30.0 | 30.0 | 30.0 | 30.0 |" in text
    per_seed = text.split("## Per seed", 1)[1].split("\n## ", 1)[0]
    slip = per_seed.split("### SAC has the lowest foot slip in all scenarios: foot slip (m/s)\n", 1)[1].split("###")[0]
    assert "| SAC | flat-contact | 0.0500 | 0.0510 | 0.0520 | 0.0530 | 0.0540 |" in slip  # the verdict's own data
    assert "| PPO | flat-contact | 0.0900 | 0.0910 | 0.0920 | 0.0930 | 0.0940 |" in slip
    assert (tmp_path / "study" / "report" / "fig_seeds.png").stat().st_size > 10_000


def _sim2sim(returns: tuple[float, float], learned: tuple[bool, bool], gait: tuple[float, float] = (30.0, 20.0)):
    """A RUN/eval/sim2sim.json as `spotbench sim2sim` writes it (the keys the report reads)."""

    def entry(own: float, other: float) -> dict:
        return {"own": own, "other": other, "gap": other - own, "relative": (other - own) / abs(own), "gap_se": 1.0}

    def gaps(ret: tuple[float, float]) -> dict:
        return {
            "return_mean": entry(*ret),
            "mean_forward_velocity": entry(0.3, 0.2),
            "fall_rate": {**entry(0.1, 0.2), "relative": None},
        }

    beats = {e: {"gain": 1.0, "gain_se": 0.1, "learned": k} for e, k in zip(("pybullet", "mujoco"), learned)}
    return {
        "trained_in": "pybullet",
        "transferred_to": "mujoco",
        "seeds": [4_000_000 + i for i in range(5)],
        "gap": {"policy": gaps(returns), "open_loop": gaps(gait)},
        "beats_open_loop": beats,
        "survives": learned[1] if learned[0] else None,
    }


def test_the_transfer_gap_is_shown_only_for_a_study_with_sim2sim_results(tmp_path):
    study = make_study(tmp_path / "study", seeds=3)
    without = _report(study)
    assert "sim-to-sim" not in without and "mujoco" not in without.lower()
    learned = {"ars": [(True, True)] * 3, "sac": [(True, False), (True, True), (False, False)], "ppo": [(False, False)]}
    for algo, runs in learned.items():
        for seed, pair in enumerate(runs):
            path = study / "runs" / algo / "flat-contact" / f"seed{seed}" / "eval" / "sim2sim.json"
            path.write_text(json.dumps(_sim2sim((40.0 + seed, 20.0 + seed), pair)))
    text = _report(study)
    heading = "## Transfer to another engine (sim-to-sim)\n"
    section = text.split(heading, 1)[1].split("\n## ", 1)[0] + "\n"
    assert text.replace(heading + section, "") == without  # the rest of the report as it was
    assert "in pybullet, the engine it trained in, and in mujoco, on the same 5 seeds" in section
    assert "| policy | scenario | runs | return in pybullet | return in mujoco | return gap (%) |" in section
    assert "| ARS | flat-contact | 3 | 41.0 [40.0, 42.0] | 21.0 [20.0, 22.0] |" in section
    assert "| -48.8 [-50.0, -47.6] | -33.3 [-33.3, -33.3] | 0.100 → 0.200 | 3 of 3 | 3 of 3 |" in section
    assert "| SAC | flat-contact | 3 |" in section and "| 2 of 3 | 1 of 2 |" in section
    assert "| PPO | flat-contact | 1 |" in section and "| 0 of 1 | none to carry |" in section
    assert "| open-loop gait | flat-contact | — | 30.0 | 20.0 | -33.3 | -33.3 | 0.100 → 0.200 | — | — |" in section
    assert (
        "- SAC in flat-contact: 2 of 3 runs beat the open-loop gait in pybullet; 1 of those 2 still do in mujoco."
        in section
    )
    assert "![sim-to-sim per run](fig_transfer.png)" in section
    assert (study / "report" / "fig_transfer.png").stat().st_size > 10_000

    (study / SEED0 / "eval" / "sim2sim.json").write_text('{"trained_in": "pybullet"}')
    with pytest.raises(UsageError, match="sim2sim.json has no"):
        write_report(study)


def test_the_budget_table_gives_the_env_steps_each_cell_used(tmp_path):
    study = make_study(tmp_path / "study", seeds=2)
    curve = study / "runs" / "ars" / "flat-contact" / "seed1" / "learning_curve.csv"
    curve.write_text(curve.read_text().replace("\n30000,", "\n25700,"))  # an ARS run short of the budget
    text = _report(study).split("## Budget", 1)[1].split("\n## ", 1)[0]
    assert "| ARS | flat-contact | 2 | 25,700 to 30,000 |" in text
    assert "| PPO | flat-contact | 2 | 30,000 |" in text
    assert "| open-loop gait | flat-contact | — | — |" in text


LOSS_WITHOUT_CONTACTS = {"ars": 5.0, "sac": 10.0, "ppo": 30.0}


def _sensed_rough_study(root: Path, loss: dict[str, float]) -> Path:
    """Rough ground trained with and without contacts; each run without them scores `loss` less."""
    study = make_study(
        root,
        spec_changes={"terrains": ["rough"], "sensing": ["contact", "no-contact"], "final_episodes_by_terrain": {}},
    )
    for folder in [study / "open-loop", *(study / "runs" / algo for algo in ALGOS)]:
        for scenario in ("rough-contact", "rough-no-contact"):
            shutil.copytree(folder / "flat-contact", folder / scenario)
            for seed_dir in [p for p in (folder / scenario).glob("seed*")] or [folder / scenario]:
                algo = "open-loop" if folder.name == "open-loop" else folder.name
                seed = int(seed_dir.name[4:]) if seed_dir.name.startswith("seed") else 0
                values = _summary(algo, seed, "rough")
                if scenario == "rough-no-contact" and algo != "open-loop":
                    values["return_mean"] -= loss[algo]
                _write_eval(seed_dir, f"{scenario}-randomized", values)
        shutil.rmtree(folder / "flat-contact")
    return study


def test_contact_sensing_is_valued_pair_by_pair_and_the_ppo_claim_is_judged(tmp_path):
    from spotbench.report.sensing import contact_claim

    study = _sensed_rough_study(tmp_path / "study", LOSS_WITHOUT_CONTACTS)
    text = _report(study)
    section = text.split("## What contact sensing is worth", 1)[1].split("\n## ", 1)[0]
    assert "| rough | PPO | 3 | 30.0 [30.0, 30.0] | 1.00 [" in section
    assert "| rough | ARS | 3 | 5.00 [5.00, 5.00] |" in section
    assert "| rough | open-loop gait | — | 0 | — |" in section  # the same episodes in both scenarios
    row = contact_claim(load_study(study))
    assert row is not None and row.verdict.startswith("supported")
    assert row.probabilities == (
        "P(PPO loses more than ARS) = 1.00 [1.00, 1.00]",
        "P(PPO loses more than SAC) = 1.00 [1.00, 1.00]",
    )
    assert "PPO degrades most without contact sensing" in text.split("## Summary", 1)[1].split("## ", 1)[0]
    rough = claim_row(load_study(study), CLAIMS[5])  # SAC best on rough ground: judged under each sensing
    assert [p.split(" = ")[0] for p in rough.probabilities] == [
        "P(SAC better than ARS) in rough-contact",
        "P(SAC better than ARS) in rough-no-contact",
        "P(SAC better than PPO) in rough-contact",
        "P(SAC better than PPO) in rough-no-contact",
    ]
    other = _sensed_rough_study(tmp_path / "other", {"ars": 30.0, "sac": 10.0, "ppo": 5.0})
    assert contact_claim(load_study(other)).verdict.startswith("contradicted")


def test_a_study_with_one_sensing_per_terrain_has_no_contact_section(tmp_path):
    from spotbench.report.sensing import contact_claim

    study = make_study(tmp_path / "study")
    assert "What contact sensing is worth" not in _report(study)
    assert contact_claim(load_study(study)) is None


def test_a_growing_study_judges_each_claim_on_the_scenarios_with_enough_runs_and_says_which_wait(tmp_path):
    study = make_study(tmp_path / "study", spec_changes={"terrains": ["flat", "rough"]})
    for folder in [study / "open-loop", *(study / "runs" / algo for algo in ALGOS)]:
        shutil.copytree(folder / "flat-contact", folder / "rough-contact")
    for seed in (1, 2):  # rough-contact has one SAC run so far
        shutil.rmtree(study / "runs" / "sac" / "rough-contact" / f"seed{seed}")
    data = load_study(study)
    slip = claim_row(data, CLAIMS[1])  # "SAC has the lowest foot slip in all scenarios"
    assert slip.claim.endswith("(judged on flat-contact; rough-contact: fewer than 3 runs of each algorithm yet)")
    assert slip.verdict.startswith("supported")  # on flat-contact's 3 runs per cell, not "1 run per cell"
    shutil.rmtree(study / "runs" / "sac" / "flat-contact" / "seed2")  # no scenario is complete: all are judged
    sparse = claim_row(load_study(study), CLAIMS[1])
    assert "judged on" not in sparse.claim and sparse.verdict.startswith("not resolved: 1 run per cell")
