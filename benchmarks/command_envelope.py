"""The open-loop steered gait's envelope (issue 41): achieved against commanded body velocity,
measured before anything trains, so that the training ranges (CommandConfig) lie inside what the
gait itself achieves.

    python benchmarks/command_envelope.py [--seeds 4] [--seconds 10] [--settle 2] [--json out.json]
    python benchmarks/command_envelope.py --smoke     # 1 seed, 1.5 s episodes, 3 commands: that it runs

1. The grid: forward -0.15..0.35 m/s, lateral +-0.15 m/s, yaw +-1 rad/s (each alone), stop (the
   zero command) and arcs, on flat and rough ground, randomized physics, seeds 0..seeds-1, the
   zero action (the open-loop commanded gait: commands on, `options={"command": ...}` holding one
   command all episode). Per command: the mean achieved body-frame vx, vy (the base's true
   velocity in its heading frame) and yaw rate after the settling time, with the standard error
   over seeds, the RMS of the per-step errors (they include the trot's own sway), and falls.
2. Stand or step in place: the zero command with the gait standing (GaitConfig.lift_travel, the
   default) and stepping in place (lift_travel 0): from rest, and after walking (0.25 m/s) or
   turning (0.8 rad/s) for 3 s; the drift of position (cm) and heading (degrees) over the last
   5 s, mean over seeds and both terrains.

The numbers of docs/steering.md and CommandConfig's docstring come from this script.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spotbench.envs.config import scenario  # noqa: E402
from spotbench.envs.spot_env import SpotMicroEnv  # noqa: E402
from spotbench.gait.command import Command  # noqa: E402

FORWARD = (-0.15, -0.1, -0.05, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35)
LATERAL = (-0.15, -0.1, -0.05, 0.05, 0.1, 0.15)
YAW = (-1.0, -0.75, -0.5, -0.25, 0.25, 0.5, 0.75, 1.0)
ARCS = ((0.2, 0.0, 0.5), (0.2, 0.0, -0.5), (0.1, 0.0, 1.0), (0.15, 0.1, 0.0), (0.15, -0.1, 0.3))


def grid() -> list[tuple[str, Command]]:
    rows = [("forward", Command(vx, 0.0, 0.0)) for vx in FORWARD]
    rows += [("lateral", Command(0.0, vy, 0.0)) for vy in LATERAL]
    rows += [("yaw", Command(0.0, 0.0, wz)) for wz in YAW]
    rows += [("stop", Command())]
    rows += [("arc", Command(*c)) for c in ARCS]
    return rows


def _env(terrain: str, seconds: float, lift_travel: float | None = None) -> SpotMicroEnv:
    config = scenario(terrain, randomize=True, commands=True, horizon=int(round(seconds / 0.02)))
    if lift_travel is not None:
        config = replace(config, gait=replace(config.gait, lift_travel=lift_travel))
    return SpotMicroEnv(config=config)


def _se(values: list[float]) -> float:
    return float(np.std(values, ddof=1) / math.sqrt(len(values))) if len(values) > 1 else 0.0


def track(env: SpotMicroEnv, command: Command, seeds: int, settle: float) -> dict:
    """Mean achieved vx, vy, wz after `settle` seconds, per seed; their means and SEs; RMS errors."""
    settle_steps = int(round(settle / env.dt))
    zero = np.zeros(14)
    means: list[list[float]] = []
    errors: list[list[float]] = []
    falls = 0
    for seed in range(seeds):
        env.reset(seed=seed, options={"command": command})
        achieved = []
        steps = 0
        while True:
            _, _, terminated, truncated, info = env.step(zero)
            steps += 1
            if steps > settle_steps:
                m = info["metrics"]
                achieved.append((m["vx"], m["vy"], m["wz"]))
                errors.append([m["vx_error"], m["vy_error"], m["wz_error"]])
            if terminated or truncated:
                falls += bool(info["fell"])
                break
        if achieved:
            means.append(np.mean(achieved, axis=0).tolist())
    out: dict = {"command": list(command), "falls": falls, "episodes": seeds}
    for k, name in enumerate(("vx", "vy", "wz")):
        values = [m[k] for m in means]
        out[name] = float(np.mean(values)) if values else float("nan")
        out[f"{name}_se"] = _se(values)
        out[f"{name}_rms_error"] = (
            float(np.sqrt(np.mean(np.square([e[k] for e in errors])))) if errors else float("nan")
        )
    return out


def _yaw(env: SpotMicroEnv) -> float:
    r = env.world.state().rotation
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


def drift(env: SpotMicroEnv, before: Command, seeds: int, seconds: float) -> dict:
    """Position and heading drift over the last 5 s under the zero command, after `before` for 3 s
    (from rest when `before` is zero)."""
    zero = np.zeros(14)
    start_stop = min(3.0, seconds / 2)
    measure_from = max(seconds - 5.0, start_stop)
    moved, turned, falls = [], [], 0
    for seed in range(seeds):
        env.reset(seed=seed, options={"command": before})
        steps, origin, heading = 0, None, 0.0
        while True:
            if steps == int(round(start_stop / env.dt)):
                env.set_command(Command())
            if steps == int(round(measure_from / env.dt)):
                origin, heading = env.world.state().position[:2].copy(), _yaw(env)
            _, _, terminated, truncated, info = env.step(zero)
            steps += 1
            if terminated or truncated:
                falls += bool(info["fell"])
                break
        if origin is not None and not info["fell"]:
            moved.append(float(np.linalg.norm(env.world.state().position[:2] - origin)) * 100)
            turned.append(abs(math.degrees((_yaw(env) - heading + math.pi) % (2 * math.pi) - math.pi)))
    return {
        "drift_cm": float(np.mean(moved)) if moved else float("nan"),
        "drift_cm_se": _se(moved),
        "turn_deg": float(np.mean(turned)) if turned else float("nan"),
        "turn_deg_se": _se(turned),
        "falls": falls,
    }


def _cell(mean: float, se: float) -> str:
    return f"{mean:+7.3f}±{se:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--settle", type=float, default=2.0)
    parser.add_argument("--terrains", nargs="+", default=["flat", "rough"], choices=["flat", "rough"])
    parser.add_argument("--json", type=Path)
    parser.add_argument("--smoke", action="store_true", help="1 seed, 1.5 s episodes, 3 commands: check that it runs")
    args = parser.parse_args()
    commands = grid()
    if args.smoke:
        args.seeds, args.seconds, args.settle, args.terrains = 1, 1.5, 0.5, ["flat"]
        commands = [commands[6], commands[-1], ("yaw", Command(0.0, 0.0, 0.5))]
    out: dict = {"settings": vars(args) | {"json": str(args.json) if args.json else None}, "grid": {}, "idle": {}}
    print(
        f"achieved body velocity, open-loop commanded gait (zero action), {args.seeds} seeds, {args.seconds:g} s "
        f"episodes, means after {args.settle:g} s; ± one SE over seeds; RMS of the per-step errors"
    )
    print(
        f"{'terrain':7} {'kind':8} {'command vx,vy,wz':>18} {'vx m/s':>14} {'vy m/s':>14} {'wz rad/s':>14} "
        f"{'rms vx':>7} {'rms vy':>7} {'rms wz':>7} {'falls':>5}"
    )
    for terrain in args.terrains:
        env = _env(terrain, args.seconds)
        rows = []
        try:
            for kind, command in commands:
                r = track(env, command, args.seeds, args.settle) | {"kind": kind}
                rows.append(r)
                print(
                    f"{terrain:7} {kind:8} {str(command):>18} {_cell(r['vx'], r['vx_se'])} "
                    f"{_cell(r['vy'], r['vy_se'])} {_cell(r['wz'], r['wz_se'])} {r['vx_rms_error']:7.3f} "
                    f"{r['vy_rms_error']:7.3f} {r['wz_rms_error']:7.3f} {r['falls']:3d}/{r['episodes']}"
                )
        finally:
            env.close()
        out["grid"][terrain] = rows
    print("\nzero command: stand (lift_travel default) or step in place (lift_travel 0); drift over the last 5 s")
    print(f"{'terrain':7} {'before':>16} {'mode':>14} {'position cm':>14} {'heading deg':>14} {'falls':>5}")
    befores = {
        "from rest": Command(),
        "after walking": Command(0.25, 0.0, 0.0),
        "after turning": Command(0.0, 0.0, 0.8),
    }
    for terrain in args.terrains:
        out["idle"][terrain] = {}
        for mode, lift in (("stand", None), ("step in place", 0.0)):
            env = _env(terrain, args.seconds, lift)
            try:
                for label, before in befores.items():
                    d = drift(env, before, args.seeds, args.seconds)
                    out["idle"][terrain][f"{mode}, {label}"] = d
                    print(
                        f"{terrain:7} {label:>16} {mode:>14} {d['drift_cm']:8.2f}±{d['drift_cm_se']:.2f} "
                        f"{d['turn_deg']:8.2f}±{d['turn_deg_se']:.2f} {d['falls']:3d}/{args.seeds}"
                    )
            finally:
                env.close()
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
