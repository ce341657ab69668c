"""Can SAC train faster on this CPU? Candidates side by side, in one run, on the study's own SAC.

Every candidate is the SAC that `spotbench train` and the study build (the trainer's builder:
Table 1, the project's initialisation of the mean and log-std heads), at one gradient step per
environment step, 2x256 networks, batch 256; only the execution differs:

- baseline           today's trainer: 1 env, an update after every env step, 1 torch thread
- threads2           the same with torch.set_num_threads(2)
- freq8              train_freq 8, gradient_steps 8 (8 env steps, then 8 updates)
- envs2              2 environments (the trainer's subprocess vec env), gradient_steps 2
                     per vectorised step

Each candidate first fills the buffer with `learning_starts` random steps (untimed), then is timed
over `--steps` env steps; the candidates take turns `--repeats` times so that other load on the
machine falls on all of them alike, and the best repeat counts. Beside them: the updates alone
(`model.train` on the filled buffer, 1 and 2 threads), the FLOPs of one update and this CPU's
float32 matrix-multiply rate at the networks' size, which bound what any SAC implementation at
this update-to-data ratio can reach here. Overlapping collection with updates (RL Zoo's
ParallelTrainCallback) can at best hide the collection time; its bound is printed from the same
measurements.

    python benchmarks/sac_speed.py [--steps 1200] [--max-seconds 60] [--repeats 2] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

from spotbench.train import runner
from spotbench.train.hyperparams import SACParams, params_for

SCENARIO = "flat-contact"


@dataclass(frozen=True)
class Candidate:
    name: str
    threads: int = 1
    train_freq: int = 1
    gradient_steps: int = 1
    n_envs: int = 1

    @property
    def updates_per_env_step(self) -> float:
        return self.gradient_steps / (self.train_freq * self.n_envs)


CANDIDATES = (
    Candidate("baseline"),
    Candidate("threads2", threads=2),
    Candidate("freq8", train_freq=8, gradient_steps=8),
    Candidate("envs2", gradient_steps=2, n_envs=2),
)


@contextmanager
def _envs(n_envs: int) -> Iterator[None]:
    """The trainer's builder with its env factory asked for `n_envs` environments: exactly the
    change that adopting vectorised collection would make to it."""
    original = runner._vec_env
    if n_envs > 1:
        runner._vec_env = lambda config, workers=1: original(config, n_envs)  # type: ignore[assignment]
    try:
        yield
    finally:
        runner._vec_env = original  # type: ignore[assignment]


def build(candidate: Candidate, seed: int = 0):  # noqa: ANN201 (an SB3 SAC and its VecEnv)
    """The study's SAC (runner._build), with the candidate's collection schedule."""
    spec = runner.TrainSpec.create(
        "sac", SCENARIO, seed, 1_000_000, hyperparams={"gradient_steps": candidate.gradient_steps}
    )
    params = spec.params
    assert isinstance(params, SACParams)
    with _envs(candidate.n_envs):
        model, env = runner._build(spec, spec.config, None)
    model.train_freq = TrainFreq(candidate.train_freq, TrainFrequencyUnit.STEP)
    return model, env, params


CHUNK = 64
"""Env steps per timed `learn` call: a multiple of every candidate's train_freq x envs."""


def env_steps_per_s(candidate: Candidate, steps: int, max_s: float) -> tuple[float, int, float]:
    """Training env steps/s after the random warm-up, over `steps` steps or `max_s` seconds,
    whichever ends first (on a loaded machine a candidate can crawl); the steps timed; and the
    warm-up's env steps/s (collection alone: random actions, no updates)."""
    torch.set_num_threads(candidate.threads)
    model, env, params = build(candidate)
    try:
        start = time.perf_counter()
        model.learn(params.learning_starts)
        collect = model.num_timesteps / (time.perf_counter() - start)
        before = model.num_timesteps
        start = time.perf_counter()
        while model.num_timesteps - before < steps and time.perf_counter() - start < max_s:
            model.learn(CHUNK, reset_num_timesteps=False)
        timed = model.num_timesteps - before
        return timed / (time.perf_counter() - start), timed, collect
    finally:
        env.close()


def updates_per_s(threads: int, updates: int = 200, max_s: float = 30.0) -> float:
    """Gradient updates alone on a buffer of `learning_starts` random steps (`updates` of them,
    or as many as `max_s` seconds allow)."""
    torch.set_num_threads(threads)
    model, env, params = build(CANDIDATES[0])
    try:
        model.learn(params.learning_starts + 1)
        done, start = 0, time.perf_counter()
        while done < updates and time.perf_counter() - start < max_s:
            model.train(gradient_steps=10, batch_size=params.batch_size)
            done += 10
        return done / (time.perf_counter() - start)
    finally:
        env.close()


def update_flops(obs: int, act: int, hidden: tuple[int, ...], batch: int) -> float:
    """FLOPs of one SB3 SAC gradient step: the actor on obs and next obs, the two target critics,
    the two critics forward and backward for their loss, and the actor loss back through the
    critics into the actor (a backward pass costs about twice its forward pass)."""

    def macs(sizes: list[int]) -> int:
        return sum(a * b for a, b in zip(sizes, sizes[1:]))

    actor = macs([obs, *hidden, 2 * act])  # mean and log-std heads
    critic = macs([obs + act, *hidden, 1])
    total = actor + (actor + 2 * critic) + 3 * 2 * critic + (3 * 2 * critic + 2 * actor)
    return 2.0 * total * batch


def matmul_flops_per_s(n: int, threads: int, repeats: int = 400) -> float:
    """float32 n x n by n x n products, the networks' dominant shape at batch n."""
    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(20):
        a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2.0 * n**3 * repeats / (time.perf_counter() - start)


def cpu_name() -> str:
    """The CPU's model name (Linux), else the architecture."""
    cpuinfo = Path("/proc/cpuinfo")
    names = (
        [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines() if line.startswith("model name")]
        if cpuinfo.is_file()
        else []
    )
    return names[0] if names else platform.machine()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1200, help="timed env steps per candidate and repeat")
    parser.add_argument("--max-seconds", type=float, default=60.0, help="cap on each candidate's timed part")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json", help="also write the results here")
    args = parser.parse_args()

    runs: dict[str, list[float]] = {c.name: [] for c in CANDIDATES}
    collect: list[float] = []
    for _ in range(args.repeats):
        for c in CANDIDATES:
            rate, timed, collect_rate = env_steps_per_s(c, args.steps, args.max_seconds)
            runs[c.name].append(rate)
            if c == CANDIDATES[0]:
                collect.append(collect_rate)
            print(f"  {c.name}: {rate:.1f} env steps/s over {timed} steps", flush=True)
    best = {name: max(rates) for name, rates in runs.items()}
    alone = {t: updates_per_s(t) for t in (1, 2)}
    p = params_for("sac")
    config = runner.env_config_for(SCENARIO)
    env = runner._make_env(config)
    obs, act = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    flops = update_flops(obs, act, p.net_arch, p.batch_size)
    mm = {t: matmul_flops_per_s(p.net_arch[0], t) for t in (1, 2)}

    base = best["baseline"]
    print(
        f"\nSAC env steps/s, up to {args.steps} timed steps ({args.max_seconds:.0f} s at most) "
        f"after {p.learning_starts} random ones, best of {args.repeats} ({cpu_name()}, {os.cpu_count()} cores):"
    )
    print(
        f"{'candidate':10} {'threads':>7} {'train_freq':>10} {'grad_steps':>10} {'envs':>4} "
        f"{'upd/step':>8} {'env steps/s':>11} {'vs baseline':>11}"
    )
    for c in CANDIDATES:
        print(
            f"{c.name:10} {c.threads:7d} {c.train_freq:10d} {c.gradient_steps:10d} {c.n_envs:4d} "
            f"{c.updates_per_env_step:8.1f} {best[c.name]:11.1f} {best[c.name] / base:10.2f}x"
        )
    # Overlap: collection (its warm-up rate, random actions) on one core while the rest of a
    # training step, the update, runs on the other.
    step_s, collect_s = 1 / base, 1 / max(collect)
    update_s = step_s - collect_s
    print(f"updates alone: {alone[1]:.1f}/s (1 thread), {alone[2]:.1f}/s (2 threads)")
    print(
        f"one update: {flops / 1e9:.2f} GFLOP; {p.net_arch[0]}^3 float32 matmul: "
        f"{mm[1] / 1e9:.0f} GFLOP/s (1 thread), {mm[2] / 1e9:.0f} GFLOP/s (2 threads)"
    )
    print(
        f"  compute bound at 1 thread: {mm[1] / flops:.0f} updates/s; SB3 reaches {alone[1] * flops / mm[1]:.0%} of it"
    )
    print(
        f"overlap bound (collection, {collect_s * 1e3:.1f} ms of a {step_s * 1e3:.1f} ms step, "
        f"hidden behind the update on a second core): {step_s / max(update_s, collect_s):.2f}x"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {
                    "runs": runs,
                    "best": best,
                    "collect_env_steps_per_s": collect,
                    "updates_alone": alone,
                    "update_flops": flops,
                    "matmul_flops_per_s": mm,
                    "steps": args.steps,
                },
                f,
                indent=2,
            )


if __name__ == "__main__":
    main()
