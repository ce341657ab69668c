"""Do two x86 CPUs compute the same environment? This machine, and this machine taking the kernels
an AVX2-only CPU takes (an AMD EPYC up to Zen 3: OpenBLAS's Haswell kernels, numpy's dispatch
without AVX-512), each with the env's short products computed two ways:

- fused: as spotbench computes them (spotbench.fused: sequential fused multiply-adds, defined to
  the bit on every CPU);
- numpy @: as spotbench computed them before issue #30 (numpy hands them to OpenBLAS, whose
  AVX-512 kernels fuse and whose AVX2 kernels round each product first).

For each of the four it prints the env fingerprint, and replays the committed open-loop
evaluations of docs/verdict-study (the study's evaluation seeds, randomized, flat and rough
ground): the largest difference of any episode's return and of any step count from the committed
numbers. That is how far the CPUs' round-off carries through contact dynamics, measured, and the
margin a fingerprint that rounds would need. Last, the cost: env steps per second with each.

    python benchmarks/cpu_agreement.py [--episodes N]     # N episodes per terrain (default: all)
    python benchmarks/cpu_agreement.py --smoke             # 1 episode each: that it runs
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "docs" / "verdict-study" / "open-loop"
CONDITIONS = {"flat-contact": "flat-contact-randomized", "rough-no-contact": "rough-no-contact-randomized"}


def use_numpy_products() -> None:
    """The env's products as before issue #30: numpy's @, that is OpenBLAS's kernels."""
    import numpy as np

    from spotbench.envs import spot_env
    from spotbench.sim import sensors

    sensors.transpose_times = lambda matrix, vector: matrix.T @ vector  # type: ignore[assignment]
    spot_env.sum_of_squares = lambda x: float(np.asarray(x) @ np.asarray(x))  # type: ignore[assignment]


def measure(products: str, episodes: int | None) -> dict:
    """In this process: the fingerprint, the replay's largest differences, the env's step rate."""
    if products == "numpy":
        use_numpy_products()
    import numpy as np

    from spotbench.envs.config import env_config_for
    from spotbench.envs.rollout import evaluate_policy, open_loop_policy
    from spotbench.envs.spot_env import SpotMicroEnv
    from spotbench.seeds import STUDY as STUDY_SEEDS
    from spotbench.seeds import block
    from spotbench.train.fingerprint import compute_env_fingerprint

    out: dict = {"fingerprint": compute_env_fingerprint(), "return": 0.0, "steps": 0, "episodes": 0}
    steps, seconds = 0, 0.0
    for scenario, condition in CONDITIONS.items():
        committed = json.loads((STUDY / scenario / "eval" / f"{condition}.json").read_text())
        wanted = committed["episodes"][:episodes]
        env = SpotMicroEnv(config=env_config_for(scenario, committed["horizon"]))
        start = time.perf_counter()
        try:
            now = evaluate_policy(env, open_loop_policy(), block(STUDY_SEEDS, len(wanted)))
        finally:
            env.close()
        seconds += time.perf_counter() - start
        for mine, theirs in zip(now, wanted):
            out["return"] = max(out["return"], abs(mine.episode_return - theirs["episode_return"]))
            out["steps"] = max(out["steps"], abs(mine.steps - theirs["steps"]))
            steps += mine.steps
        out["episodes"] += len(wanted)
    out["steps_per_s"] = steps / seconds
    out["numpy"] = np.__version__
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, help="episodes per terrain (default: every committed one)")
    parser.add_argument("--smoke", action="store_true", help="1 episode per terrain: that it runs")
    parser.add_argument("--measure", choices=("fused", "numpy"), help=argparse.SUPPRESS)  # the child's part
    args = parser.parse_args()
    episodes = 1 if args.smoke else args.episodes
    if args.measure:
        print(json.dumps(measure(args.measure, episodes)))
        return
    from spotbench.machine import avx2_kernel_environment, cpu_record, describe

    rows = {}
    for kernels, extra in (("this CPU's", {}), ("an AVX2 CPU's", avx2_kernel_environment())):
        for products in ("fused", "numpy"):
            command = [sys.executable, __file__, "--measure", products]
            command += ["--episodes", str(episodes)] if episodes else []
            done = subprocess.run(command, env=os.environ | extra, capture_output=True, text=True, check=True)
            rows[(kernels, products)] = json.loads(done.stdout.strip().splitlines()[-1])
            print(f"  measured {kernels} kernels, {products} products", flush=True)
    first = next(iter(rows.values()))
    print(
        f"\n{describe(cpu_record())}; committed open-loop evaluations of docs/verdict-study replayed: "
        f"{first['episodes']} episodes (flat and rough ground, randomized)"
    )
    print(
        f"{'kernels':15} {'products':9} {'env fingerprint':17} {'max |return diff|':>18} "
        f"{'max |steps diff|':>17} {'env steps/s':>12}"
    )
    for (kernels, products), r in rows.items():
        print(
            f"{kernels:15} {products:9} {r['fingerprint']:17} {r['return']:18.3g} {r['steps']:17d} "
            f"{r['steps_per_s']:12.0f}"
        )


if __name__ == "__main__":
    main()
