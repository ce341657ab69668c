"""Does a 4 M run pass through the 300 k policy? (issue 43) Each budget-study run keeps the policy a
run of 300 k env steps would have ended with (RUN/milestones/300000, spotbench.train.milestones);
if training is deterministic, that is the committed verdict-study run of the same algorithm and
seed, to the bit. This compares the two exports array by array and says which CPU trained each.

    python scripts/budget_passes_through.py [--budget docs/budget-study] [--verdict docs/verdict-study]
    python scripts/budget_passes_through.py --run runs/ars/flat-contact/seed0 --against RUN
                                                      # one milestone against a 300 k run of your own
    python scripts/budget_passes_through.py --smoke   # a tiny short run against a tiny long one

A milestone not exported yet (its run still training) is exported on the fly from its model into a
temporary folder. Prints one line per run and exits 0; "identical" means every array (weights,
observation filter) is equal bit for bit and the env-step counts agree.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.errors import UsageError
from spotbench.machine import describe
from spotbench.study.share import export_dir, is_exported
from spotbench.train.milestones import milestone_dir
from spotbench.train.rundir import RunDir

MILESTONE = 300_000


def _arrays(export: Path) -> dict[str, np.ndarray]:
    with np.load(export / "arrays.npz", allow_pickle=False) as data:
        return {key: data[key] for key in data.files}


def _steps(export: Path) -> int:
    return int(json.loads((export / "controller.json").read_text())["source"]["env_steps"])


def _cpu(run: Path) -> str:
    """The CPU that finished a run, as its status.json says (runs made before it was recorded say nothing)."""
    status = json.loads((run / "status.json").read_text())
    cpu = status.get("cpu")
    return describe(cpu) if isinstance(cpu, dict) else "not recorded"


def compare(milestone_export: Path, reference_export: Path) -> tuple[bool, float, int, int]:
    """(identical, largest absolute difference, env steps of each) of two exports."""
    mine, theirs = _arrays(milestone_export), _arrays(reference_export)
    if mine.keys() != theirs.keys():
        return False, float("inf"), _steps(milestone_export), _steps(reference_export)
    worst = max(float(np.abs(mine[k] - theirs[k]).max()) for k in mine)
    same = all(np.array_equal(mine[k], theirs[k]) for k in mine)
    a, b = _steps(milestone_export), _steps(reference_export)
    return same and a == b, worst, a, b


def _exported(run: Path, tmp: Path) -> Path:
    """The run's export, made into `tmp` when the run keeps only its model so far."""
    if is_exported(run):
        return export_dir(run)
    from spotbench.train.export import export_run

    return export_run(run, tmp / "export", force=True)


def check(budget: Path, verdict: Path, milestone: int = MILESTONE) -> list[str]:
    """One line per budget-study run that has passed the milestone."""
    lines = []
    for run in sorted(budget.glob("runs/*/*/seed*")):
        kept = milestone_dir(run, milestone)
        if RunDir(kept).state() != "finished":
            continue
        reference = verdict / run.relative_to(budget)
        if not is_exported(reference):
            lines.append(f"{run.relative_to(budget)}: no committed run to compare with")
            continue
        with tempfile.TemporaryDirectory(prefix="spotbench-budget-") as tmp:
            same, worst, mine, theirs = compare(_exported(kept, Path(tmp)), export_dir(reference))
        verdict_text = "identical" if same else f"differs (largest difference {worst:.3g})"
        lines.append(
            f"{run.relative_to(budget)}: {verdict_text}; env steps {mine:,} against {theirs:,}; "
            f"trained on {_cpu(kept)} against {_cpu(reference)}"
        )
    return lines


def against(run: Path, reference: Path, milestone: int = MILESTONE) -> str:
    """One budget-study run's milestone against another run of that budget (a run directory,
    exported on the fly, or an export)."""
    kept = milestone_dir(run, milestone)
    if RunDir(kept).state() != "finished":
        raise UsageError(f"{run} has not kept its {milestone:,} milestone (yet)")
    with tempfile.TemporaryDirectory(prefix="spotbench-budget-") as tmp:
        theirs = reference if (reference / "controller.json").is_file() else _exported(reference, Path(tmp) / "theirs")
        same, worst, mine, steps = compare(_exported(kept, Path(tmp)), theirs)
    verdict_text = "identical" if same else f"differs (largest difference {worst:.3g})"
    return f"{run}: {verdict_text}; env steps {mine:,} against {steps:,} of {reference}"


def smoke() -> list[str]:
    """A tiny ARS run of 1,000 steps against a tiny 2,000-step run that keeps its 1,000 milestone."""
    from spotbench.study.share import share_run
    from spotbench.train.runner import train

    with tempfile.TemporaryDirectory(prefix="spotbench-budget-smoke-") as tmp:
        root = Path(tmp)
        options: dict[str, Any] = dict(
            workers=1, eval_episodes=1, horizon=50, hyperparams={"n_delta": 4, "n_top": 2}, progress=False
        )
        for study, steps, milestones in (("verdict", 1000, ()), ("budget", 2000, (1000,))):
            run = train("ars", "flat-contact", 0, steps, root / study / "runs/ars/flat-contact/seed0", **options,
                        eval_every=steps // 2, milestones=milestones)  # fmt: skip
            if study == "verdict":
                share_run(run, "runs/ars/flat-contact/seed0")
        return check(root / "budget", root / "verdict", 1000)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--budget", type=Path, default=Path("docs/budget-study"))
    parser.add_argument("--verdict", type=Path, default=Path("docs/verdict-study"))
    parser.add_argument("--smoke", action="store_true", help="a tiny short run against a tiny long one")
    parser.add_argument("--run", type=Path, help="one budget-study run (its path inside --budget), with --against")
    parser.add_argument(
        "--against", type=Path, help="a finished run of the milestone's budget (or its export) to compare --run with"
    )
    args = parser.parse_args(argv)
    try:
        if (args.run is None) != (args.against is None):
            raise UsageError("--run and --against go together")
        if args.smoke:
            lines = smoke()
        elif args.run is not None:
            lines = [against(args.budget / args.run, args.against)]
        else:
            for folder in (args.budget, args.verdict):
                if not folder.is_dir():
                    raise UsageError(f"{folder}: no such study directory")
            lines = check(args.budget, args.verdict)
    except UsageError as exc:
        print(f"budget_passes_through: {exc}", file=sys.stderr)
        return 2
    print("\n".join(lines) if lines else "no budget-study run has passed 300 k env steps yet")
    return 0


if __name__ == "__main__":
    sys.exit(main())
