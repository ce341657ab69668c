"""What a noisy I2C bus costs the verdict study's policies on the robot: each committed export
runs the robot's own loop (`robot sim`: spotbench.deploy.runtime through the emulated PCA9685 and
MPU-6050, spotbench/evaluate/rehearsal.py) from a standing start on flat ground, the loop's block
transfers failing with each chance in --rates (BusFaults, errno 121), on the same seeds at every
rate; the distance walked, the falls, and what the loop did about the failures.

    python scripts/noisy_bus.py                        # ARS, SAC, PPO flat-contact seed 0, 5 seeds x 10 s
    python scripts/noisy_bus.py RUN_OR_EXPORT ... --rates 0 0.05 0.2 --seeds 3 --seconds 10
    python scripts/noisy_bus.py --smoke                # one policy, one seed, 1 s: that it runs

Deterministic: the physics, the sensor noise and the failures are all seeded, so the figures do
not depend on the machine's load.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from spotbench.deploy import Controller
from spotbench.deploy.runtime import termination_tilt
from spotbench.evaluate.rehearsal import BusFaults, rehearse

STUDY = Path(__file__).resolve().parent.parent / "docs/verdict-study/runs"
DEFAULT = [STUDY / algo / "flat-contact" / "seed0" / "export" for algo in ("ars", "sac", "ppo")]
RATES = (0.0, 0.02, 0.1, 0.2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("exports", nargs="*", type=Path, help="export directories (default: three committed ones)")
    parser.add_argument("--rates", nargs="+", type=float, default=list(RATES), help="chances a transfer fails")
    parser.add_argument("--seeds", type=int, default=5, help="episodes per rate, seeds 0..N-1")
    parser.add_argument("--seconds", type=float, default=10.0, help="walking time per episode")
    parser.add_argument("--smoke", action="store_true", help="one policy, one seed, 1 s: that it runs")
    args = parser.parse_args()
    exports = [Path(p) for p in args.exports] or DEFAULT
    if args.smoke:
        exports, args.rates, args.seeds, args.seconds = DEFAULT[:1], [0.0, 0.1], 1, 1.0
    print(
        f"{'policy':<34} {'rate':>5} {'distance m':>11} {'falls':>6} {'outages':>8} "
        f"{'retried/s':>10} {'held reads/s':>13} {'failed frames/s':>16}"
    )
    for export in exports:
        controller = Controller.load(export)
        tilt = termination_tilt(controller, None, export)  # a committed export: from its run's config.json
        label = "/".join(export.parts[-4:-1]) if export.name == "export" else str(export)
        for rate in args.rates:
            runs = [
                rehearse(
                    controller,
                    seed=seed,
                    seconds=args.seconds,
                    start="stand",
                    faults=BusFaults(rate, seed=seed),
                    max_tilt=tilt,
                )
                for seed in range(args.seeds)
            ]
            distance = np.array([r.distance for r in runs])
            spread = distance.std(ddof=1) if len(runs) > 1 else 0.0
            per_s = args.seeds * args.seconds
            print(
                f"{label:<34} {rate:>5.2f} {distance.mean():>6.2f} ±{spread:>4.2f}"
                f" {sum(r.fell or r.result.fell for r in runs):>6} {sum(r.result.outage for r in runs):>8}"
                f" {sum(r.result.retries for r in runs) / per_s:>10.1f}"
                f" {sum(r.result.imu_misses for r in runs) / per_s:>13.2f}"
                f" {sum(r.result.write_misses for r in runs) / per_s:>16.2f}"
            )


if __name__ == "__main__":
    main()
