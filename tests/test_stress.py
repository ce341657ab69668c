"""`spotbench stress`: a policy and the open-loop gait on the same stress seeds at every level of
every family, in a run or a whole study (skipping what is done), and the report's robustness
section, claims and owner's view on stress results shaped like the real ones."""

from __future__ import annotations

import json
import shutil

import pytest

from spotbench.cli import main
from spotbench.evaluate.stress_families import FAMILIES, FAMILY
from spotbench.report.build import summary
from spotbench.report.data import Provenance, RunData, StudyData
from spotbench.report.robustness import (
    ROBUSTNESS_CLAIMS,
    curve,
    load_stress,
    owner_view,
    robustness_claims,
    robustness_section,
)
from spotbench.seeds import STRESS, block
from spotbench.study.layout import open_loop_dir, run_dir
from spotbench.study.spec import make_spec


def test_every_family_has_a_nominal_and_at_least_three_levels_on_each_terrain():
    for family in FAMILIES:
        for terrain in ("flat", "rough"):
            levels = family.levels_on(terrain)
            assert len(levels) >= (1 if family.name == "engine" else 3), (family.name, terrain)
            assert family.nominal_on(terrain) not in levels
    assert FAMILY["rough_ground"].levels_on("flat") == (1.0, 1.5, 2.0, 2.5)  # rough ground itself, flat-trained
    assert FAMILY["rough_ground"].levels_on("rough") == (1.5, 2.0, 2.5)


def test_a_run_is_stressed_beside_the_open_loop_gait_on_the_same_episodes(tiny_runs, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(tiny_runs["ars"][0], run)
    args = ["stress", str(run), "--episodes", "2", "--families", "imu_noise", "pushes", "--workers", "1"]
    assert main([*args, "--dry-run"]) == 0
    assert "2 walkers (policies and open-loop gaits), 16 conditions, 32 episodes" in capsys.readouterr().out
    assert main(args) == 0
    table = capsys.readouterr().out
    result = json.loads((run / "eval" / "stress.json").read_text())
    for who in ("policy", "open_loop"):
        record = result[who]
        assert record["seeds"] == block(STRESS, 2) and set(record["families"]) == {"imu_noise", "pushes"}
        nominal = record["nominal"]["return_mean"]
        for name, levels in (("imu_noise", (2.0, 4.0, 8.0)), ("pushes", (0.5, 1.0, 1.5, 2.0))):
            entry = record["families"][name]
            assert [v["level"] for v in entry["levels"]] == list(levels)
            for v in entry["levels"]:
                assert len(v["returns"]) == 2 and v["normalized_return"] == pytest.approx(v["return_mean"] / nominal)
            assert entry["levels"][0]["perturbation"] == {FAMILY[name].field: levels[0]}
    gait = result["open_loop"]["families"]["imu_noise"]["levels"]
    assert all(v["normalized_return"] == 1.0 for v in gait)  # the gait never reads its sensors
    assert "IMU noise (x configured std): 8" in table and "written:" in table
    assert main(["stress", str(run), "--families", "nope"]) == 2
    assert "unknown stress family 'nope'" in capsys.readouterr().err


def test_a_study_is_stressed_once_and_its_results_feed_the_robustness_section(one_run_study, tmp_path, capsys):
    from spotbench.errors import UsageError
    from spotbench.report.data import load_study

    study = one_run_study
    kept = run_dir(study, "ars", "flat-contact", 0)
    args = ["stress", str(study), "--episodes", "1", "--families", "friction", "--workers", "2"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "ars rough-no-contact seed 0: not finished or no policy kept, skipped" in out
    assert "2 stress results written" in out
    policy = json.loads((kept / "eval" / "stress.json").read_text())
    gait = json.loads((open_loop_dir(study, "flat-contact") / "eval" / "stress.json").read_text())
    assert policy["path"] == "runs/ars/flat-contact/seed0" and policy["policy"]["terrain"] == "flat"
    assert gait["open_loop"]["policy"] == "open-loop gait" and gait["open_loop"]["seeds"] == block(STRESS, 1)
    trained = json.loads((kept / "config.json").read_text())["fingerprint"]["env"]
    for record in (policy["policy"], gait["open_loop"]):  # the code that computed each, the run's own
        assert record["fingerprint"]["env"] == trained and set(record["commit"] or {}) <= {"sha", "dirty"}
    before = (kept / "eval" / "stress.json").read_bytes()
    assert main(args) == 0
    assert "already has runs/ars/flat-contact/seed0/eval/stress.json" in capsys.readouterr().out
    assert (kept / "eval" / "stress.json").read_bytes() == before
    lines = robustness_section(load_study(study), tmp_path)
    assert (
        "## Robustness beyond training (stress suite)" in lines and (tmp_path / "fig_robustness_friction.png").is_file()
    )
    assert any(f"have the runs' env fingerprint `{trained}`" in line for line in lines)
    # a result computed by another simulation is named as such, not pooled silently
    written = json.loads((kept / "eval" / "stress.json").read_text())
    written["policy"]["fingerprint"]["env"] = "0123456789abcdef"
    (kept / "eval" / "stress.json").write_text(json.dumps(written))
    lines = robustness_section(load_study(study), tmp_path)
    named = "another env fingerprint than the runs'** (`0123456789abcdef`: ARS flat-contact seed 0)"
    assert any(named in line for line in lines)
    written["policy"]["fingerprint"]["env"] = 7
    (kept / "eval" / "stress.json").write_text(json.dumps(written))
    with pytest.raises(UsageError, match=r"corrupt file .*stress\.json: fingerprints and the commit must be strings"):
        robustness_section(load_study(study), tmp_path)
    assert main(["stress", str(study), "--json", str(tmp_path / "x.json")]) == 2


ROBUSTNESS = {"ars": 0.6, "sac": 0.9, "ppo": 0.3}
"""Each algorithm's synthetic normalized return at the hardest level of every family."""


def _record(robust: float, seed: int, pushed_falls: float) -> dict:
    """A stress result shaped like `spotbench stress`'s: three families, the return falling
    linearly from the nominal to `robust` at the last level."""
    families = {}
    for name in ("imu_noise", "rough_ground", "pushes"):
        family = FAMILY[name]
        levels = family.levels_on("flat")
        rows = []
        for i, level in enumerate(levels):
            ratio = 1 - (1 - robust) * (i + 1) / len(levels) + 0.01 * seed
            falls = pushed_falls * (i + 1) / len(levels) if name == "pushes" else 0.0
            rows.append({"level": level, "return_mean": 200 * ratio, "normalized_return": ratio, "fall_rate": falls})
        families[name] = {
            "group": family.group,
            "label": family.label,
            "nominal_level": family.nominal_on("flat"),
            "levels": rows,
        }
    return {"seeds": [1, 2], "nominal": {"return_mean": 200.0, "fall_rate": 0.0}, "families": families}


def test_robustness_is_judged_from_curves_with_intervals_and_leave_one_out(tmp_path):
    spec = make_spec("verdict", algos=("ars", "sac", "ppo"), seeds=5, horizon=50)
    data = StudyData(tmp_path, spec)
    for algo, robust in ROBUSTNESS.items():
        for scenario in ("flat-contact", "rough-no-contact"):
            for seed in range(5):
                curve_rows = [{"env_steps": s, "return_mean": 1.0} for s in (1, 2, 3, 4)]
                data.runs[(algo, scenario, seed)] = RunData(
                    curve_rows, {}, Provenance("env", f"trainer-{algo}", "c" * 40)
                )
                path = run_dir(tmp_path, algo, scenario, seed) / "eval" / "stress.json"
                path.parent.mkdir(parents=True)
                falls = {"sac": 0.0, "ars": 0.5, "ppo": 1.0}[algo] if seed else 1.0
                path.write_text(json.dumps({"policy": _record(robust, seed, falls)}))
    gait = open_loop_dir(tmp_path, "flat-contact") / "eval" / "stress.json"
    gait.parent.mkdir(parents=True)
    gait.write_text(json.dumps({"open_loop": _record(0.5, 0, 0.5)}))
    stress = load_stress(data)
    c = curve(stress.runs[("sac", "flat-contact", 0)], "pushes")
    assert c is not None and c.levels == (0.0, 0.5, 1.0, 1.5, 2.0) and c.normalized[0] == 1.0
    assert c.area == pytest.approx(sum((a + b) / 2 * 0.5 for a, b in zip(c.normalized, c.normalized[1:])) / 2.0)

    rows = {r.claim.split(" (")[0]: r for r in robustness_claims(data, stress)}
    assert set(rows) == {claim.text for claim in ROBUSTNESS_CLAIMS}
    for text in ("SAC is the most robust to sensing noise", "SAC is the most practical for deployment"):
        assert rows[text].verdict == "supported", rows[text]
        assert any("P(SAC better than PPO)" in p for p in rows[text].probabilities)
    assert rows["PPO is the most sensitive to noise and randomization"].verdict == "supported"
    assert (
        "P(PPO more sensitive than ARS)"
        in rows["PPO is the most sensitive to noise and randomization"].probabilities[0]
    )
    assert "read as: the most robust over all families" in rows["SAC is the most practical for deployment"].claim

    lines = robustness_section(data, tmp_path / "report")
    text = "\n".join(lines)
    assert "P(ARS more robust than SAC)" in text and "| pushes (pushes) |" in text
    for name in ("heatmap", "imu_noise", "rough_ground", "pushes"):
        assert (tmp_path / "report" / f"fig_robustness_{name}.png").is_file()
    shown = summary(data, list(rows.values()))  # the summary shows the section's heat map too
    assert "![robustness per algorithm and family](fig_robustness_heatmap.png)" in shown

    views = owner_view(stress)
    sac = views[("sac", "flat-contact", 1)]
    areas = {name: curve(stress.runs[("sac", "flat-contact", 1)], name).area for name in stress.families()}
    assert (sac.worst_family, sac.worst) == min(areas.items(), key=lambda item: item[1])
    assert sac.largest_push == 2.0  # it never fell when pushed
    assert views[("ppo", "flat-contact", 1)].largest_push == 0.0  # fell at every push
    recommended = [k for k, v in views.items() if v.recommended]
    assert sorted(recommended) == [("sac", "flat-contact", 4), ("sac", "rough-no-contact", 4)]

    for seed in range(3):  # a stress run under way: PPO's rough-ground runs not stressed yet
        del stress.runs[("ppo", "rough-no-contact", seed)]
    partial = {r.claim.split(" (")[0]: r for r in robustness_claims(data, stress)}
    note = "(judged on flat-contact; rough-no-contact: stress results of fewer than 3 runs of each algorithm yet)"
    assert all(r.claim.endswith(note) for r in partial.values())
    assert partial["SAC is the most robust to sensing noise"].verdict == "supported"  # on flat-contact's full cells

    # one result computed in another simulation than the runs': named, and no verdict from it
    stress.code[("sac", "flat-contact", 2)] = Provenance("another-env", None, "d" * 40)
    foreign = {r.claim.split(" (")[0]: r for r in robustness_claims(data, stress)}
    reason = "no verdict: not one code (stress results of SAC flat-contact seed 2 computed with another env fingerprint"
    assert all(r.verdict.startswith(reason) for r in foreign.values()), foreign
    stress.code.clear()
    stress.code[("sac", "flat-contact", 2)] = Provenance("env", None, "d" * 40)  # the runs' own: judged
    assert {r.claim.split(" (")[0]: r.verdict for r in robustness_claims(data, stress)} == {
        k: r.verdict for k, r in partial.items()
    }


def test_a_study_without_stress_results_has_no_section(tmp_path):
    data = StudyData(tmp_path, make_spec("verdict", algos=("ars",), seeds=1, horizon=50))
    assert robustness_section(data, tmp_path) == [] and robustness_claims(data) == []


def test_a_corrupt_stress_result_is_a_one_line_error(tmp_path):
    from spotbench.errors import UsageError

    data = StudyData(tmp_path, make_spec("verdict", algos=("ars",), seeds=1, horizon=50))
    data.runs[("ars", "flat-contact", 0)] = RunData([], {})
    path = run_dir(tmp_path, "ars", "flat-contact", 0) / "eval" / "stress.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"policy": {"nominal": {}}}))
    with pytest.raises(UsageError, match="not a stress result"):
        load_stress(data)


def test_the_pretrained_policies_table_gives_a_robot_owner_each_exports_worst_family_and_largest_push(tmp_path):
    """On the committed verdict study's ARS flat-contact seed 0, with its committed stress result."""
    from pathlib import Path

    from spotbench.report.data import load_study
    from spotbench.report.policies import policies_section
    from spotbench.report.robustness import OWNER_HEADER

    committed = Path(__file__).parent.parent / "docs" / "verdict-study"
    study = tmp_path / "study"
    shutil.copytree(committed / "open-loop" / "flat-contact", study / "open-loop" / "flat-contact")
    spec = json.loads((committed / "study.json").read_text()) | {"algos": ["ars"], "scenario_list": ["flat-contact"]}
    (study / "study.json").write_text(json.dumps(spec))
    shutil.copytree(committed / "runs" / "ars" / "flat-contact" / "seed0", run_dir(study, "ars", "flat-contact", 0))
    lines = policies_section(load_study(study), tmp_path)
    header = next(line for line in lines if line.startswith("| run (its export/)"))
    assert header.endswith(" | ".join(OWNER_HEADER) + " |")
    (row,) = [line for line in lines if line.startswith(f"| `{run_dir(study, 'ars', 'flat-contact', 0)}`")]
    assert "**(recommended)**" in row and row.endswith(" N·s |")  # the only export of its scenario
    (study / "runs" / "ars" / "flat-contact" / "seed0" / "eval" / "stress.json").unlink()
    assert "largest push survived" not in "\n".join(policies_section(load_study(study), tmp_path))
