"""The environment's throughput beside another commit's, in one run on one machine:

    python benchmarks/env_throughput_against.py a2a3610 [--steps 5000] [--rounds 2]
    python benchmarks/env_throughput_against.py --smoke     # HEAD, 200 steps, one round: that it runs

Exports the other commit's files (`git archive`, which leaves the repository as it is) into a
temporary folder and times `measure(terrain)` of each version in its own subprocess,
alternating, so that both see the same machine state; prints the best round of each. Both
versions' `measure` step the open-loop gait with randomization on and count resets, so their env
steps/s compare directly.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBE = (
    "import json, sys\n"
    "from spotbench.envs.benchmark import measure\n"
    "r = measure(sys.argv[1], steps=int(sys.argv[2]))\n"
    "print('RATE', json.dumps(r.env_steps_per_s))\n"
)


def rate(tree: Path, terrain: str, steps: int) -> float:
    out = subprocess.run(
        [sys.executable, "-c", PROBE, terrain, str(steps)],
        cwd=tree,
        env={"PYTHONPATH": str(tree), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=True,
    )
    # PyBullet's C library writes to stdout too (older commits let it): take the marked line.
    return float(next(line for line in out.stdout.splitlines() if line.startswith("RATE ")).split()[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev", nargs="?", help="the commit to compare with (--smoke: HEAD)")
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--smoke", action="store_true", help="HEAD, 200 steps, one round: check that it runs")
    args = parser.parse_args()
    if args.smoke:
        args.rev, args.steps, args.rounds = args.rev or "HEAD", 200, 1
    if args.rev is None:
        parser.error("the commit to compare with is required")
    with tempfile.TemporaryDirectory() as tmp:
        other = Path(tmp) / "other"
        other.mkdir()
        archive = subprocess.run(["git", "archive", args.rev], cwd=ROOT, check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(other)], input=archive, check=True)
        best: dict[tuple[str, str], float] = {}
        for _ in range(args.rounds):
            for terrain in ("flat", "rough"):
                for label, tree in (("this tree", ROOT), (args.rev, other)):
                    value = rate(tree, terrain, args.steps)
                    best[label, terrain] = max(best.get((label, terrain), 0.0), value)
    print(f"{'version':12} {'terrain':8} {'env steps/s':>12} {'real-time factor':>17}")
    for (label, terrain), value in sorted(best.items(), key=lambda kv: (kv[0][1], kv[0][0] != "this tree")):
        print(f"{label:12} {terrain:8} {value:12.0f} {value * 0.02:17.1f}")
    print(json.dumps({f"{label} {terrain}": value for (label, terrain), value in best.items()}))


if __name__ == "__main__":
    main()
