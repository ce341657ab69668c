"""SAC's speed on this CPU: the study's SAC against plain Stable-Baselines3, side by side, and the
roofline of its update.

1. Whole commands, one after the other on the same single core (sched_setaffinity), each timed
   from start to exit, start-up included, taking turns `--repeats` times (the best counts):
   - plain SB3: `stable_baselines3.SAC` in float32 on the registered env (2x256 networks, batch
     256, one gradient step per env step, 1000 random steps first), observations unfiltered;
   - `spotbench train --algo sac` as a study runs it (Table 1, the three stated changes, the
     observation filter, its evaluations and checkpoints, with evaluations reduced to 1 episode at
     the start and the end), with SAC's update computed by SB3 (`--set update=sb3`, the exact
     float32 update), by the lean update in float32, and by the lean update pinned to bfloat16
     as the verdict study pins it: its bfloat16 products as this CPU computes them by default
     (natively with AMX or AVX-512 BF16, else in float32 from bfloat16 operands), and on a CPU
     with native bfloat16 also computed in float32 (SPOTBENCH_BFLOAT16_PRODUCTS=float32: what a
     CPU without it does), so that one machine shows what the other costs. Without native
     bfloat16, PyTorch's own emulation (SPOTBENCH_BFLOAT16_PRODUCTS=torch, about 40 times slower
     than float32 on an AMD Zen 3) is timed over a tenth of the steps.
   - with `--sbx-python PYTHON` (an interpreter where `sbx-rl`, SAC in JAX, is installed; it is
     not a spotbench dependency): plain SBX SAC, the same plain SAC as SB3's, its update compiled
     by XLA on one thread.
2. The updates alone (`model.train` on a filled buffer) for each update and precision.
3. The roofline: the FLOPs of one SmoothSAC update (its matrix products), this CPU's rate for a
   256x256x256 product in each precision, and how close each update comes to that bound.

    python benchmarks/sac_speed.py [--steps 6000] [--repeats 2] [--core 0] [--json out.json]
                                   [--sbx-python /path/to/venv-with-sbx/bin/python]
    python benchmarks/sac_speed.py --smoke     # 150 steps a command: that it runs, not how fast
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from spotbench.machine import cpu_model
from spotbench.train.hyperparams import SACParams, params_for
from spotbench.train.precision import BF16_PRODUCTS_VARIABLE, fast_bfloat16

SCENARIO = "flat-contact"
PLAIN = """
import os, sys
os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"  # SBX: one thread
import torch, gymnasium, spotbench
from {library} import SAC
torch.set_num_threads(1)
env = gymnasium.make("spotbench/SpotMicro-v0")
model = SAC("MlpPolicy", env, batch_size=256, learning_starts={starts}, train_freq=1, gradient_steps=1,
            policy_kwargs={{"net_arch": [256, 256]}}, seed=0, verbose=0)
model.learn({steps})
"""


def commands(
    steps: int, starts: int, folder: Path, sbx_python: str | None = None, emulated_updates: int = 50
) -> dict[str, tuple[list[str], int]]:
    """The command lines compared, by name, each with the env steps it runs: PyTorch's bfloat16
    emulation, about 40 times slower than float32, at least `emulated_updates` steps past the
    random ones and a tenth of the others' steps."""

    def spotbench(n: int, *options: str) -> list[str]:
        command = [sys.executable, "-m", "spotbench.cli", "train", "--algo", "sac", "--steps", str(n)]
        command += ["--eval-every", str(n), "--eval-episodes", "1", "--no-progress"]
        return [*command, "--set", f"learning_starts={starts}", *options]

    def products(how: str) -> list[str]:
        return ["env", f"{BF16_PRODUCTS_VARIABLE}={how}"]

    sizes = {"steps": steps, "starts": starts}
    plain = {
        "plain SB3 SAC (float32)": ([sys.executable, "-c", PLAIN.format(library="stable_baselines3", **sizes)], steps)
    }
    if sbx_python:
        plain["plain SBX SAC (JAX, float32)"] = ([sbx_python, "-c", PLAIN.format(library="sbx", **sizes)], steps)
    pinned = ["--set", "precision=bfloat16"]
    ours = {
        "spotbench train, update=sb3 (float32)": (
            spotbench(steps, "--set", "update=sb3", "--out", str(folder / "a")),
            steps,
        ),
        "spotbench train, lean float32": (
            spotbench(steps, "--set", "precision=float32", "--out", str(folder / "b")),
            steps,
        ),
    }
    if fast_bfloat16("cpu"):
        ours["spotbench train, lean bfloat16 (native)"] = (spotbench(steps, *pinned, "--out", str(folder / "c")), steps)
        ours["spotbench train, lean bfloat16 (computed in float32)"] = (
            [*products("float32"), *spotbench(steps, *pinned, "--out", str(folder / "d"))],
            steps,
        )
    else:
        ours["spotbench train, lean bfloat16 (computed in float32)"] = (
            spotbench(steps, *pinned, "--out", str(folder / "c")),
            steps,
        )
        few = max(starts + emulated_updates, steps // 10)
        ours["spotbench train, lean bfloat16 (PyTorch's emulation)"] = (
            [*products("torch"), *spotbench(few, *pinned, "--out", str(folder / "d"))],
            few,
        )
    return plain | ours


def timed(command: list[str], core: int) -> float:
    """Wall time of `command` run on core `core` alone (start-up included)."""
    start = time.perf_counter()
    subprocess.run(command, check=True, preexec_fn=lambda: os.sched_setaffinity(0, {core}))  # noqa: PLW1509
    return time.perf_counter() - start


def updates_per_s(update: str = "lean", precision: str = "auto", updates: int = 200, max_s: float = 30.0) -> float:
    """Gradient updates alone (SAC's and CAPS's steps) on a buffer of `learning_starts` random
    steps, with the given update and precision."""
    from spotbench.train.builders import build
    from spotbench.train.spec import TrainSpec

    torch.set_num_threads(1)
    spec = TrainSpec.create("sac", SCENARIO, 0, 1_000_000, hyperparams={"update": update, "precision": precision})
    model, env = build(spec, spec.config, None)
    try:
        model.learn(spec.params.learning_starts + 1)
        model.train(gradient_steps=10, batch_size=spec.params.batch_size)
        done, start = 0, time.perf_counter()
        while done < updates and time.perf_counter() - start < max_s:
            model.train(gradient_steps=10, batch_size=spec.params.batch_size)
            done += 10
        return done / (time.perf_counter() - start)
    finally:
        env.close()


def update_flops(obs: int, act: int, hidden: tuple[int, ...], batch: int) -> float:
    """FLOPs of the matrix products of one SmoothSAC update (spotbench.train.sac_update), in
    multiply-adds x 2. Per sample, an actor pass costs A and a critic pass C multiply-adds; a
    backward pass costs 2 (weights and inputs) or 1 (inputs only) passes. SAC's step: the actor on
    observations and next observations (2A), the two target critics (2C), the two critics forward
    and back (6C), the actor's loss through the critics to the action (4C) and back through the
    actor (2A); CAPS's step: the actor on three batches forward and back (9A)."""

    def macs(sizes: list[int]) -> int:
        return sum(a * b for a, b in zip(sizes, sizes[1:]))

    actor = macs([obs, *hidden, 2 * act])
    critic = macs([obs + act, *hidden, 1])
    return 2.0 * batch * (13 * actor + 12 * critic)


def matmul_flops_per_s(n: int, dtype: torch.dtype, repeats: int = 400) -> float:
    """n x n by n x n products in `dtype` on one thread: the networks' dominant shape at batch n."""
    torch.set_num_threads(1)
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    for _ in range(20):
        a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2.0 * n**3 * repeats / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6000, help="env steps per command")
    parser.add_argument("--repeats", type=int, default=2, help="turns each command takes (the best counts)")
    parser.add_argument("--core", type=int, default=0, help="the one core every measurement runs on")
    parser.add_argument("--smoke", action="store_true", help="150 steps a command: check that it runs")
    parser.add_argument("--json", help="also write the results here")
    parser.add_argument("--sbx-python", help="a Python with sbx-rl installed: also time plain SBX SAC (JAX)")
    args = parser.parse_args()
    steps, starts, repeats, emulated = (150, 100, 1, 5) if args.smoke else (args.steps, 1000, args.repeats, 50)
    os.sched_setaffinity(0, {args.core})

    walls: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="spotbench-sac-speed-") as tmp:
        for turn in range(repeats):
            folder = Path(tmp) / str(turn)
            for name, (command, n) in commands(steps, starts, folder, args.sbx_python, emulated).items():
                walls.setdefault(name, []).append(timed(command, args.core) / n)
                print(f"  {name}: {1 / walls[name][-1]:.1f} env steps/s", flush=True)
    rates = {name: 1 / min(w) for name, w in walls.items()}
    plain = rates["plain SB3 SAC (float32)"]
    print(
        f"\nSAC, {steps} env steps per command ({starts} random first), start-up included, "
        f"one core ({cpu_model()}), best of {repeats}:"
    )
    float32 = rates["spotbench train, lean float32"]
    print(f"{'command':55} {'env steps/s':>11} {'vs plain SB3':>12} {'time vs lean float32':>20}")
    for name, rate in rates.items():
        print(f"{name:55} {rate:11.1f} {rate / plain:11.2f}x {float32 / rate:19.2f}x")

    p = params_for("sac")
    assert isinstance(p, SACParams)
    obs, act = 16, 14
    flops = update_flops(obs, act, p.net_arch, p.batch_size)
    precisions = {"float32": torch.float32} | ({"bfloat16": torch.bfloat16} if fast_bfloat16("cpu") else {})
    mm = {name: matmul_flops_per_s(p.net_arch[0], dtype) for name, dtype in precisions.items()}
    configs = [("sb3", "float32"), ("lean", "float32")] + [("lean", name) for name in precisions if name != "float32"]
    alone = {f"{u} {prec}": updates_per_s(u, prec, updates=50 if args.smoke else 300) for u, prec in configs}
    print(f"\nroofline: one update is {flops / 1e9:.2f} GFLOP of matrix products (batch {p.batch_size}, 2x256)")
    for name, rate in mm.items():
        print(f"  {p.net_arch[0]}^3 {name} product: {rate / 1e9:.0f} GFLOP/s -> at most {rate / flops:.0f} updates/s")
    for name, rate in alone.items():
        precision = name.split()[1]
        bound = mm[precision] / flops
        print(f"  updates alone, {name}: {rate:.1f}/s, {rate / bound:.0%} of the {precision} bound")
    if args.json:
        record = {"steps": steps, "env_steps_per_s": rates, "update_flops": flops}
        record |= {"matmul_flops_per_s": mm, "updates_alone_per_s": alone, "cpu": cpu_model()}
        Path(args.json).write_text(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
