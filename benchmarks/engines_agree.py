"""PyBullet and MuJoCo side by side on what the environment's users see (issue 18):

    python benchmarks/engines_agree.py [--episodes 10] [--seconds 10] [--json out.json]
    python benchmarks/engines_agree.py --smoke     # 2 episodes of 0.5 s: that it runs

1. The servo's step response (FL abduction, hip and knee, the base held in the air): rise time
   (10 to 90 %) and overshoot in PyBullet, in MuJoCo with its exact joint armature (the default),
   and in MuJoCo with the armature carried on the child links as PyBullet must carry it.
2. The open-loop gait (zero action), randomized, on flat and rough ground, seeds 0..episodes-1 in
   each engine (the same physics draws and the same ground for a seed): mean forward speed, falls,
   mean slip and mean |pitch|.

The numbers of docs/simulator.md come from this script.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spotbench.envs.spot_env import SpotMicroEnv  # noqa: E402
from spotbench.sim.step_response import held_world, step_response  # noqa: E402

VARIANTS = ("pybullet", "mujoco", "mujoco, armature on links")
STEPS = [("abduction", 0, 0.2), ("hip", 1, 0.5), ("knee", 2, -0.8)]


def measured_step(variant: str, joint: int, step: float) -> dict[str, float]:
    world = held_world("pybullet" if variant == "pybullet" else "mujoco", armature_on_links=variant == VARIANTS[2])
    try:
        response = step_response(world, joint, step)
    finally:
        world.close()
    return {"rise_s": response.rise_s, "overshoot": response.overshoot}


def gait(variant: str, terrain: str, episodes: int, seconds: float) -> dict[str, float]:
    engine = "pybullet" if variant == "pybullet" else "mujoco"
    env = SpotMicroEnv(terrain=terrain, randomize=True, engine=engine, horizon=int(round(seconds / 0.02)))
    if variant == "mujoco, armature on links":
        env.world.armature_on_links()
    speeds, falls, slips, pitches = [], 0, [], []
    try:
        for seed in range(episodes):
            env.reset(seed=seed)
            slip = pitch = 0.0
            steps = 0
            while True:
                _, _, terminated, truncated, info = env.step(np.zeros(14))
                steps += 1
                slip += info["metrics"]["slip_speed"]
                pitch += abs(info["metrics"]["pitch"])
                if terminated or truncated:
                    break
            falls += bool(info["fell"])
            speeds.append(info["metrics"]["distance"] / (steps * env.dt))
            slips.append(slip / steps)
            pitches.append(pitch / steps)
    finally:
        env.close()
    return {
        "speed": float(np.mean(speeds)),
        "speed_se": float(np.std(speeds, ddof=1) / np.sqrt(len(speeds))) if len(speeds) > 1 else 0.0,
        "falls": falls,
        "slip": float(np.mean(slips)),
        "abs_pitch": float(np.mean(pitches)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--smoke", action="store_true", help="2 episodes of 0.5 s: check that it runs")
    args = parser.parse_args()
    if args.smoke:
        args.episodes, args.seconds = 2, 0.5
    out: dict = {"step_response": {}, "gait": {}}
    print(f"{'servo step':16} " + " ".join(f"{v:>30}" for v in VARIANTS))
    for name, joint, step in STEPS:
        rows = {v: measured_step(v, joint, step) for v in VARIANTS}
        out["step_response"][name] = rows
        cells = " ".join(f"{r['rise_s'] * 1e3:14.0f} ms {r['overshoot'] * 100:9.1f} %  " for r in rows.values())
        print(f"{name + f' {step:+.1f} rad':16} {cells}")
    print(f"\n{'open-loop gait':16} " + " ".join(f"{v:>30}" for v in VARIANTS))
    for terrain in ("flat", "rough"):
        rows = {v: gait(v, terrain, args.episodes, args.seconds) for v in VARIANTS}
        out["gait"][terrain] = rows
        cells = " ".join(
            f"{r['speed']:7.3f}±{r['speed_se']:.3f} m/s {r['falls']:2d} falls slip {r['slip']:.3f}"
            for r in rows.values()
        )
        print(f"{terrain:16} {cells}")
        base = rows["pybullet"]["speed"]
        print(f"{'':16} " + " ".join(f"{(r['speed'] / base - 1) * 100:+29.1f}%" for r in rows.values()))
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
