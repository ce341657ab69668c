"""Study grid, executor, resume after a real kill, and the report (every figure and table)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from procs import alive

from spotbench.cli import main
from spotbench.commands.options import duration_s
from spotbench.errors import UsageError
from spotbench.interrupt import descendants
from spotbench.machine import cpu_record, describe
from spotbench.report.build import write_report
from spotbench.study.deadline import Deadline, estimated_s
from spotbench.study.estimate import left_to_train, load_rates
from spotbench.study.executor import LocalExecutor
from spotbench.study.runner import plan, run_study, unfinished
from spotbench.study.spec import PRESETS, make_spec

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
    assert f"The CPU that finished each run: {describe(cpu_record())}: 4 runs." in text  # the cost section


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file() and p.name != ".lock"}


@pytest.mark.slow
def test_killed_study_reruns_to_completion_without_touching_finished_runs(tmp_path):
    study = tmp_path / "study"
    spec = dict(TINY, seeds=3, steps=1200)
    code = (
        "from spotbench.study.runner import run_study; from spotbench.study.spec import PRESETS, make_spec; "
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
        (["study", "--stop-after", "1.5h", "--out", "x"], "--stop-after: '1.5h' is not a duration (e.g. 90m"),
        (["study", "--stop-after", "2h", "--executor", "ray", "--out", "x"], "works with the local executor only"),
        (["study", "--parallel", "0", "--out", "x"], "--parallel: '0' is not a positive whole number"),
        (["study", "--parallel", "1", "--executor", "ray", "--out", "x"], "Ray schedules its own"),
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


def test_a_study_grows_by_appended_scenarios_and_keeps_its_runs(tmp_path):
    from spotbench.study.layout import load_spec
    from spotbench.study.runner import check_spec

    both = ("contact", "no-contact")
    first = make_spec("quick", **dict(TINY, algos=("ppo",), seeds=1, sensing=both, scenario_list=("flat-contact",)))
    study = run_study(first, tmp_path / "s", progress=False)
    config = (study / "runs" / "ppo" / "flat-contact" / "seed0" / "config.json").read_bytes()
    grown = dataclasses.replace(first, scenario_list=("flat-contact", "flat-no-contact"))
    assert {j.label: j for j in plan(grown, study)}["ppo flat-contact seed 0"] == plan(first, study)[-1]
    run_study(grown, study, progress=False)
    assert load_spec(study) == grown
    assert (study / "runs" / "ppo" / "flat-no-contact" / "seed0" / "eval").is_dir()
    assert (study / "runs" / "ppo" / "flat-contact" / "seed0" / "config.json").read_bytes() == config  # not redone
    for other in (
        dataclasses.replace(grown, scenario_list=("flat-contact",)),  # dropping a scenario
        dataclasses.replace(grown, scenario_list=("flat-no-contact", "flat-contact")),  # reordering them
        dataclasses.replace(grown, steps=grown.steps + 1),  # any other change
    ):
        with pytest.raises(UsageError, match="different spec"):
            check_spec(other, study)


# --- a study in stretches: --stop-after ----------------------------------------------------------
def test_a_deadline_starts_only_the_jobs_that_fit_and_a_rerun_runs_the_rest(tmp_path):
    spec = make_spec("quick", **dict(TINY, seeds=1))
    study = tmp_path / "study"
    only_references = Deadline(time.monotonic() + 600, lambda job: 0.0 if job.algo == "open-loop" else 601.0)
    run_study(spec, study, executor=LocalExecutor(2, only_references), progress=False)
    assert {(job.algo, job.seed) for job in unfinished(spec, study)} == {("ars", 0), ("ppo", 0)}
    assert not (study / "runs").exists()  # no run that did not fit was started
    assert (study / "open-loop" / "flat-contact" / "eval" / "flat-contact-randomized.json").is_file()
    run_study(spec, study, progress=False)
    assert unfinished(spec, study) == []


def _references_only(spec, study: Path) -> None:
    """The study's open-loop references, so that a test's deadline covers only its training runs."""
    references = Deadline(time.monotonic() + 600, lambda job: 0.0 if job.algo == "open-loop" else math.inf)
    run_study(spec, study, executor=LocalExecutor(1, references), progress=False)


def _gone(before: list[int]) -> list[int]:
    """This process's descendants that were not there `before` and are still alive, after a moment
    for SIGKILLed ones to leave the process table."""
    left: list[int] = []
    for _ in range(100):
        left = alive([pid for pid in descendants([os.getpid()]) if pid not in before])
        if not left:
            break
        time.sleep(0.1)
    return left


def test_a_job_running_at_the_deadline_is_stopped_and_left_to_resume(tmp_path):
    spec = make_spec("quick", **dict(TINY, algos=("ars",), seeds=1, steps=200_000))  # minutes of training
    study = tmp_path / "study"
    _references_only(spec, study)
    before = descendants([os.getpid()])
    underestimated = Deadline(time.monotonic() + 5, lambda job: 0.0)  # everything "fits"
    run_study(spec, study, executor=LocalExecutor(1, underestimated), progress=False)
    run = study / "runs" / "ars" / "flat-contact" / "seed0"
    assert json.loads((run / "status.json").read_text())["state"] != "finished"
    assert [(job.algo, job.seed) for job in unfinished(spec, study)] == [("ars", 0)]
    assert _gone(before) == []  # the pool's worker and the run's environment processes


def test_a_failed_job_is_raised_even_when_the_deadline_stops_the_others(tmp_path):
    spec = make_spec("quick", **dict(TINY, seeds=1, steps=200_000))
    study = tmp_path / "study"
    _references_only(spec, study)
    ars, ppo = [job for job in plan(spec, study) if job.algo != "open-loop"]
    broken = dataclasses.replace(ppo, hyperparams={"no_such_parameter": 1})
    finished: list[str] = []
    with pytest.raises(UsageError, match="no_such_parameter"):
        LocalExecutor(2, Deadline(time.monotonic() + 5, lambda job: 0.0)).run(
            [ars, broken], lambda job, message: finished.append(job.label)
        )
    assert finished == []  # the broken job failed, the long one was stopped at the deadline


def test_parallel_one_trains_one_run_at_a_time_within_a_stretch(tmp_path, capsys):
    """--parallel 1 (a SAC run alone on a CPU without native bfloat16): the dry run plans it, and a
    stretch under a deadline, which always runs jobs in the process pool, starts seed 1 only after
    seed 0 wrote its last file (by default, two cores start both at once)."""
    assert main(["study", "--preset", "verdict", "--out", str(tmp_path / "v"), "--dry-run", "--parallel", "1"]) == 0
    assert "local executor, 1 job at a time)" in capsys.readouterr().out
    spec = make_spec("quick", **dict(TINY, algos=("ars",)))
    study = run_study(spec, tmp_path / "study", progress=False, stop_after_s=600, parallel=1)
    assert unfinished(spec, study) == []
    mtimes = [[p.stat().st_mtime for p in (study / "runs/ars/flat-contact" / f"seed{k}").rglob("*")] for k in (0, 1)]
    assert max(mtimes[0]) <= min(mtimes[1])


def test_a_resumed_run_is_costed_by_the_steps_it_has_left(tmp_path):
    """Both where a stretch decides what to start (--stop-after) and in the dry run's table, which
    also names the runs it resumes."""
    from spotbench.study.estimate import format_plan

    spec = make_spec("quick", **dict(TINY, algos=("sac",), seeds=1, steps=300_000))
    jobs = plan(spec, tmp_path / "study")
    (job,) = [job for job in jobs if job.algo == "sac"]
    rates = load_rates()
    whole = estimated_s(job, rates)
    before = format_plan(spec, jobs, tmp_path / "study", rates, 2, 2)
    (job.out_dir / "checkpoint").mkdir(parents=True)
    (job.out_dir / "checkpoint" / "state.json").write_text(json.dumps({"env_steps": 225_000, "wall_s": 1.0}))
    assert left_to_train(job).steps == 75_000
    assert estimated_s(job, rates) < 0.3 * whole  # a quarter of the training left
    after = format_plan(spec, jobs, tmp_path / "study", rates, 2, 2)
    assert "resuming" not in before
    assert (
        "resuming from their checkpoints, counted by the env steps they have left: sac flat-contact seed 0 at 225,000"
        in after
    )
    (total,) = [line for line in after.splitlines() if line.startswith("total")]
    assert total.split()[2] == "75,000"


def test_the_plan_says_when_the_studys_own_finished_runs_took_far_from_what_it_plans(tmp_path):
    """A finished run's status.json records how long it trained on which CPU: where the rates
    plan far less than this CPU's finished runs took, the plan says by how much; runs of another
    CPU say nothing about this one's rates."""
    from spotbench.study.estimate import Rates, format_plan

    spec = make_spec("quick", **dict(TINY, algos=("ars",), seeds=1))
    study = run_study(spec, tmp_path / "study", progress=False)
    jobs = plan(spec, study)
    took = json.loads((study / "runs/ars/flat-contact/seed0/status.json").read_text())["wall_s"]
    this = cpu_record()
    instant = Rates("m", "s", {"ars": {1: 1e9}}, {"flat": 1e9, "rough": 1e9}, cpu=this)
    (note,) = [
        line for line in format_plan(spec, jobs, study, instant, 2, 2, cpu=this).splitlines() if "status.json" in line
    ]
    assert note.startswith("note: this study's 1 finished ars run on this CPU trained in ")
    ratio = float(note.split(": ")[-1].split(" times the plan")[0])
    assert ratio > 1000 and took > 0  # a run of seconds, planned at a billion env steps a second
    other = {"model": "Some Other CPU", "flags": ["avx2"]}
    assert "status.json" not in format_plan(spec, jobs, study, instant, 2, 2, cpu=other)


def test_a_plan_takes_this_cpus_rates_else_those_of_a_cpu_of_its_kind_and_record_keeps_the_others(tmp_path):
    """rates.json holds one measurement per CPU; `--record` on a second CPU adds its own, on the
    same CPU replaces it, and a CPU never measured gets the rates of one with its features."""
    from spotbench.study.estimate import record_rates

    def measurement(model: str, flags: list[str], sac: float) -> dict:
        train = {a: [{"workers": 1, "env_steps_per_s": sac}] for a in ("ars", "ppo", "sac")}
        evaluation = {"flat": 1000.0, "rough": 800.0}
        cpu = {"model": model, "flags": flags}
        return {"machine": model, "source": "test", "cpu": cpu, "train": train, "eval_env_steps_per_s": evaluation}

    path = tmp_path / "rates.json"
    avx512, avx2 = ["avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16"], ["avx2", "fma"]
    record_rates(measurement("Xeon", avx512, 58.5), path)
    record_rates(measurement("EPYC 7B13", avx2, 40.0), path)
    record_rates(measurement("EPYC 7B13", avx2, 42.0), path)  # measured again: replaces, not appends
    assert [m["cpu"]["model"] for m in json.loads(path.read_text())["measurements"]] == ["Xeon", "EPYC 7B13"]

    def sac_rate(cpu: dict) -> float:
        return load_rates(path, cpu=cpu).train["sac"][1]  # {workers: env steps/s}

    assert sac_rate({"model": "EPYC 7B13", "flags": avx2}) == 42.0
    assert sac_rate({"model": "EPYC 9654", "flags": avx2}) == 42.0  # another AVX2-only CPU: the AMD rates
    assert sac_rate({"model": "Xeon", "flags": avx512}) == 58.5
    assert sac_rate({"model": "an ARM board", "flags": []}) == 58.5  # no CPU of its kind: the first
    path.write_text('{"measurements": []}')
    with pytest.raises(UsageError, match="holds no measured rates"):
        load_rates(path)
    # the package's own file holds at least the Intel Xeon's measurement and loads on any CPU
    assert load_rates(cpu={"model": "Xeon", "flags": avx512}).cpu["model"].startswith("Intel")


def test_a_cpu_record_names_its_vendor_and_still_takes_the_committed_rates_that_predate_it(tmp_path):
    """Runs and rates record the CPU's vendor from now on; the committed rates.json's measurements
    lack it, and a record of the same model and flags takes their rates without the note that they
    are another CPU's, and replaces them when measured again. A record without one reads as before."""
    import platform

    from spotbench.study.estimate import RATES_FILE, format_plan, record_rates, same_cpu

    cpuinfo = Path("/proc/cpuinfo")
    lines = cpuinfo.read_text().splitlines() if cpuinfo.is_file() else []
    vendors = [line.split(":", 1)[1].strip() for line in lines if line.startswith("vendor_id")]
    record = cpu_record()
    assert set(record) == {"model", "vendor", "flags"}
    assert record["vendor"] == (vendors[0] if vendors else platform.processor() or None)
    intel = {"model": "Intel(R) Xeon(R) Processor", "flags": ["avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16"]}
    assert describe(intel) == "Intel(R) Xeon(R) Processor (AVX-512, native bfloat16)"
    assert (
        describe(intel | {"vendor": "GenuineIntel"})
        == "Intel(R) Xeon(R) Processor (GenuineIntel, AVX-512, native bfloat16)"
    )
    assert not same_cpu(intel, intel | {"flags": ["avx2", "fma"]}) and not same_cpu(None, intel)

    spec = PRESETS["quick"]
    jobs = plan(spec, tmp_path / "q")
    committed = json.loads(RATES_FILE.read_text())["measurements"]
    for measured in committed:
        this = measured["cpu"] | {"vendor": "GenuineIntel" if "Intel" in measured["cpu"]["model"] else "AuthenticAMD"}
        rates = load_rates(cpu=this)
        assert rates.cpu == measured["cpu"] and rates.machine == measured["machine"]
        assert "not on this CPU" not in format_plan(spec, jobs, tmp_path, rates, 2, 2, cpu=this)
    path = tmp_path / "rates.json"
    path.write_text(RATES_FILE.read_text())
    again = committed[-1] | {"cpu": committed[-1]["cpu"] | {"vendor": "AuthenticAMD"}, "source": "measured again"}
    record_rates(again, path)
    kept = json.loads(path.read_text())["measurements"]
    assert len(kept) == len(committed) and kept[-1]["source"] == "measured again"


def test_a_job_is_costed_at_the_measured_worker_count_nearest_its_own():
    """PPO measured at 1 and 2 workers: a one-worker job costs one core per measured step, a
    two-worker job two; a count never measured takes the nearest (the larger on a tie)."""
    from spotbench.study.estimate import Rates

    rates = Rates("m", "s", train={"ppo": {1: 200.0, 2: 320.0}, "sac": {1: 40.0}}, evaluation={})
    assert rates.train_core_s_per_step("ppo", 1) == 1 / 200.0
    assert rates.train_core_s_per_step("ppo", 2) == 2 / 320.0
    assert rates.train_core_s_per_step("ppo", 8) == 2 / 320.0
    assert rates.train_core_s_per_step("sac", 2) == 1 / 40.0
    assert Rates("m", "s", {"ars": {1: 1.0, 3: 3.0}}, {}).train_core_s_per_step("ars", 2) == 1.0  # 3 / 3.0


def test_the_plan_says_when_its_rates_are_another_cpus_and_when_this_one_lacks_a_pinned_precision(tmp_path):
    from spotbench.study.estimate import format_plan

    spec = PRESETS["verdict"]
    intel = {"model": "Intel(R) Xeon(R) Processor", "flags": ["avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16"]}
    jobs, rates = plan(spec, tmp_path), load_rates(cpu=intel)
    assert rates.cpu == intel
    same = format_plan(spec, jobs, tmp_path, rates, 2, 2, cpu=rates.cpu)
    assert "note:" not in same
    amd = {"model": "AMD EPYC 7B13 64-Core Processor", "flags": ["avx2", "fma"]}
    notes = format_plan(spec, jobs, tmp_path, rates, 2, 2, cpu=amd).splitlines()[-2:]
    assert notes[0].startswith(f"note: the rates were measured on {rates.cpu['model']} (AVX-512, native bfloat16)")
    assert "not on this CPU, AMD EPYC 7B13 64-Core Processor (AVX2, no native bfloat16)" in notes[0]
    assert "benchmarks/training_speed.py --record" in notes[0]
    assert notes[1].startswith("note: this CPU has no native bfloat16 and the spec pins sac to it")
    without_sac = format_plan(spec, jobs, tmp_path, rates, 2, 2, cpu=amd, only=["ars", "ppo"])
    assert "the spec pins" not in without_sac and "not on this CPU" in without_sac
    unpinned = format_plan(PRESETS["quick"], plan(PRESETS["quick"], tmp_path / "q"), tmp_path, rates, 2, 2, cpu=amd)
    assert "no native bfloat16 and the spec pins" not in unpinned


def test_stop_after_on_the_command_line_says_what_is_left(tmp_path, capsys):
    args = ["study", "--out", str(tmp_path / "s"), "--no-progress", "--no-report", "--stop-after", "1s"]
    args += ["--algos", "ars", "--terrains", "flat", "--sensing", "contact", "--seeds", "1", "--steps", "300k"]
    assert main(args) == 0
    out, err = capsys.readouterr()
    assert "2 jobs are estimated to take longer than --stop-after 1 s (the longest, ars flat-contact seed 0:" in err
    assert "study stopped (--stop-after): 2 jobs left in" in out
    assert "(open-loop flat-contact, ars flat-contact seed 0); run the same command to continue" in out
    assert (tmp_path / "s" / "study.json").is_file() and not (tmp_path / "s" / "runs").exists()


@pytest.mark.parametrize("text,seconds", [("90m", 5400), ("2h", 7200), ("1h30m", 5400), ("45s", 45), ("3600", 3600)])
def test_durations_are_written_as_people_write_them(text, seconds):
    assert duration_s(text) == seconds


@pytest.mark.parametrize("text", ["1.5h", "2x", "", "h", "²", "٣h", "-5m"])
def test_what_is_not_a_duration_is_refused(text):
    with pytest.raises(argparse.ArgumentTypeError, match="is not a duration"):
        duration_s(text)


# --- the verdict preset, part of a study now, shareable runs, restarts ---------------------------
VERDICT_TINY = {
    "algos": ("ars", "ppo"),
    "scenario_list": ("flat-contact", "rough-no-contact"),  # the verdict study's first two, to stay quick
    "seeds": 1,
    "steps": 800,
    "horizon": 40,
    "eval_points": 2,
    "curve_episodes": 1,
    "curve_episodes_by_terrain": {},
    "final_episodes": 2,
    "final_episodes_by_terrain": {"rough": 3},
    "workers": 1,
    "hyperparams": {"ars": {"n_delta": 2, "n_top": 1}, "ppo": {"rollout_length": 64, "batch_size": 32, "n_epochs": 1}},
}


def test_the_verdict_preset_is_four_scenarios_five_seeds_with_more_episodes_on_rough_ground(tmp_path):
    from spotbench.study.runner import plan
    from spotbench.study.spec import PRESETS, VERDICT_SAC_PRECISION, StudySpec

    spec = PRESETS["verdict"]
    assert spec.scenarios == ["flat-contact", "rough-no-contact", "flat-no-contact", "rough-contact"]
    assert (spec.algos, spec.seeds, spec.steps, spec.horizon, spec.eval_points) == (
        ("ars", "sac", "ppo"),
        5,
        300_000,
        500,
        20,
    )
    assert spec.shareable
    assert spec.hyperparams == {"sac": {"precision": VERDICT_SAC_PRECISION}}
    assert VERDICT_SAC_PRECISION != "auto"  # every machine that continues the study trains SAC alike
    jobs = plan(spec, tmp_path)
    assert len(jobs) == 4 + 3 * 4 * 5
    by_scenario = {j.scenario: j for j in jobs if j.algo == "sac" and j.seed == 0}
    assert [(c.terrain, c.randomize, c.episodes) for c in by_scenario["flat-contact"].conditions] == [
        ("flat", True, 20),
        ("flat", False, 20),
        ("rough", True, 80),
    ]
    assert [(c.terrain, c.randomize, c.episodes) for c in by_scenario["rough-no-contact"].conditions] == [
        ("rough", True, 80),
        ("rough", False, 80),
        ("flat", True, 20),
    ]
    assert (by_scenario["flat-contact"].curve_episodes, by_scenario["rough-no-contact"].curve_episodes) == (10, 20)
    assert all(j.shareable for j in jobs if j.algo != "open-loop")
    assert StudySpec.from_dict(json.loads(json.dumps(spec.as_dict()))) == spec


def test_a_study_json_written_before_the_verdict_preset_still_loads():
    from spotbench.study.layout import load_spec

    spec = load_spec(Path(__file__).parent.parent / "docs" / "quick-study")
    assert spec.scenarios == ["flat-contact", "flat-no-contact"] and not spec.shareable
    assert spec.final_episodes_on("rough") == spec.final_episodes == 10


def test_the_verdict_dry_run_prints_its_plan_and_honours_only(tmp_path, capsys):
    out = tmp_path / "verdict"
    assert main(["study", "--preset", "verdict", "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert "64 jobs: 4 open-loop references and 60 training runs (3 algorithms x 4 scenarios x 5 seeds)" in text
    assert (
        "scenarios: flat-contact, rough-no-contact, flat-no-contact, rough-contact; "
        "evaluation episodes per condition: flat 20, rough 80"
    ) in text
    assert "core-hours" in text and "shareable" in text
    assert main(["study", "--preset", "verdict", "--out", str(out), "--dry-run", "--only", "ars", "ppo"]) == 0
    text = capsys.readouterr().out
    assert "44 jobs: 4 open-loop references and 40 training runs (2 algorithms x 4 scenarios x 5 seeds)" in text
    assert "sac left for a later call: the study's spec is unchanged" in text
    assert "\nsac " not in text
    assert not out.exists()
    assert main(["study", "--preset", "quick", "--algos", "ars", "--out", str(out), "--only", "sac", "--dry-run"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--only sac: the study trains ars" in err[0]


def _git_would_add(study: Path, tmp_path: Path) -> list[str]:
    """What `git add` of the study takes, in a repository with this project's own .gitignore."""
    import shutil

    repo = tmp_path / "repo"
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    shutil.copy(Path(__file__).parent.parent / ".gitignore", repo / ".gitignore")
    shutil.copytree(study, repo / "docs" / "study")
    subprocess.run(["git", "-C", str(repo), "add", "docs/study"], check=True)
    listed = subprocess.run(
        ["git", "-C", str(repo), "diff", "--cached", "--name-only"], capture_output=True, text=True, check=True
    )
    return listed.stdout.split()


def test_part_of_a_shareable_study_runs_now_exported_and_pruned(tmp_path):
    import shutil

    from spotbench.deploy.bundle import read_export

    spec = make_spec("verdict", **VERDICT_TINY)
    study = tmp_path / "study"
    run_study(spec, study, progress=False, only=["ars"])
    assert json.loads((study / "study.json").read_text()) == json.loads(json.dumps(spec.as_dict()))
    assert not (study / "runs" / "ppo").exists()
    for sc in ("flat-contact", "rough-no-contact"):
        run = study / "runs" / "ars" / sc / "seed0"
        names = {p.name for p in run.iterdir()}
        assert names == {".lock", "config.json", "baseline.json", "learning_curve.csv", "status.json", "eval", "export"}
        controller, _ = read_export(run / "export")
        assert controller["source"]["run"] == f"runs/ars/{sc}/seed0"
        assert controller["source"]["fingerprint"] == json.loads((run / "config.json").read_text())["fingerprint"]
        assert (study / "open-loop" / sc / "config.json").is_file()
    before = _files(study)
    run_study(spec, study, progress=False, only=["ars"])  # done: nothing retrained or rewritten
    assert {k: v for k, v in _files(study).items() if k != "timing.json"} == {
        k: v for k, v in before.items() if k != "timing.json"
    }
    text = write_report(study).read_text()  # the pruned runs are reported; PPO's are missing, and said to be
    assert "Missing (not finished) runs, left out: ppo flat-contact seed 0, ppo rough-no-contact seed 0" in text
    assert "| ARS | rough-no-contact |" in text

    if shutil.which("git") is not None:
        run = study / "runs" / "ars" / "flat-contact" / "seed0"
        (run / "model.zip").write_bytes(b"PK")  # a stray pickle, and a run in progress beside it
        (study / "runs" / "ppo" / "flat-contact" / "seed0" / "checkpoint").mkdir(parents=True)
        (study / "runs" / "ppo" / "flat-contact" / "seed0" / "checkpoint" / "state.json").write_text("{}")
        (study / "runs" / "ppo" / "flat-contact" / "seed0" / ".status.json.12.tmp").write_text("{}")
        added = _git_would_add(study, tmp_path)
        assert "docs/study/runs/ars/flat-contact/seed0/export/arrays.npz" in added
        assert "docs/study/runs/ars/rough-no-contact/seed0/learning_curve.csv" in added
        assert "docs/study/.gitignore" in added and "docs/study/study.json" in added
        assert not [p for p in added if p.endswith((".zip", ".pkl", ".lock", ".tmp")) or "/checkpoint/" in p]


@pytest.mark.slow
def test_the_rest_of_a_shareable_study_runs_later_without_touching_what_is_done(tmp_path):
    from spotbench.study.jobs import is_done
    from spotbench.study.runner import plan
    from spotbench.train.runner import train

    spec = make_spec("verdict", **VERDICT_TINY)
    study = tmp_path / "study"
    run_study(spec, study, progress=False, only=["ars"])
    before = _files(study / "runs" / "ars")
    run_study(spec, study, progress=False, only=["ppo"])
    assert _files(study / "runs" / "ars") == before  # finished and pruned: never retrained nor rewritten
    assert all(is_done(job) for job in plan(spec, study))
    pruned = study / "runs" / "ppo" / "flat-contact" / "seed0"
    kept = _files(pruned)
    train(
        "ppo",
        "flat-contact",
        0,
        800,
        pruned,
        resume=True,
        progress=False,
        workers=1,
        eval_every=400,
        eval_episodes=1,
        horizon=40,
        hyperparams=VERDICT_TINY["hyperparams"]["ppo"],
    )
    assert _files(pruned) == kept  # a finished run, pruned, is still finished: nothing is retrained
    assert "| PPO | rough-no-contact |" in write_report(study).read_text()


def test_an_interrupted_run_that_cannot_continue_starts_again_from_nothing(tmp_path):
    from spotbench.study.jobs import execute_job
    from spotbench.study.runner import plan
    from spotbench.train.rundir import RunDir

    spec = make_spec("quick", **dict(TINY, algos=("ars",), seeds=1))
    job = next(j for j in plan(spec, tmp_path / "study") if j.algo == "ars")
    run = RunDir(job.out_dir)
    run.path.mkdir(parents=True)
    (run.config).write_text(json.dumps({"algo": "ars", "note": "another machine's start"}))
    run.write_curve(
        [
            dict.fromkeys(
                ("env_steps", "wall_s", "return_mean", "return_std", "distance_mean", "fall_rate", "baseline_return"),
                999_999.0,
            )
        ]
    )
    (run.status).write_text(json.dumps({"state": "running"}))
    assert "interrupted run started again: no checkpoint" in execute_job(job)
    config = json.loads(run.config.read_text())
    assert "fingerprint" in config and "note" not in config
    assert all(row["env_steps"] < 999_999 for row in run.curve_rows())

    # Killed after a checkpoint, then the code changed: its checkpoint is not continued either.
    config["fingerprint"]["env"] = "0" * 16
    run.config.write_text(json.dumps(config))
    run.status.write_text(json.dumps({"state": "running"}))
    assert run.checkpoint_state() is not None
    assert "interrupted run started again: its checkpoint is of code with another fingerprint" in execute_job(job)
    assert json.loads(run.config.read_text())["fingerprint"]["env"] != "0" * 16
    assert run.state() == "finished"


def test_a_study_continued_where_the_simulation_differs_says_so(tmp_path):
    from spotbench.study.runner import fingerprint_warning, plan
    from spotbench.train.fingerprint import env_fingerprint

    jobs = plan(make_spec("verdict", **VERDICT_TINY), tmp_path / "study")
    assert fingerprint_warning(jobs) is None  # nothing recorded yet
    jobs[3].out_dir.mkdir(parents=True)
    (jobs[3].out_dir / "config.json").write_text(json.dumps({"fingerprint": {"env": env_fingerprint()}}))
    assert fingerprint_warning(jobs) is None  # recorded by this code
    jobs[4].out_dir.mkdir(parents=True)
    (jobs[4].out_dir / "config.json").write_text(json.dumps({"fingerprint": {"env": "0123456789abcdef"}}))
    warning = fingerprint_warning(jobs)
    assert warning is not None and f"fingerprint {env_fingerprint()}, 1 of the study's runs 0123456789abcdef" in warning
