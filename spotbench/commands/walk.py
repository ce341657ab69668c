"""`spotbench walk`: the open-loop Bezier trot, or a trained policy (`--policy`), measured the way
every policy is; as a table, JSON, a GIF or in PyBullet's window (spotbench/evaluate/watch.py).

With `--command VX,VY,WZ` or a timed `--commands "VX,VY,WZ@T ..."` (issue 41, docs/steering.md)
the environment takes velocity commands and the gait steers to them; the achieved body velocity
of each command is printed beside it."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from spotbench.envs.config import CommandConfig, reward_term_names
from spotbench.envs.rollout import summarize
from spotbench.errors import UsageError
from spotbench.evaluate.minimap import with_paths
from spotbench.evaluate.watch import (
    GIF_FRAME_STRIDE,
    OPEN_LOOP,
    Walker,
    load_walker,
    schedule_steps,
    walk_episodes,
    write_gif,
)
from spotbench.gait.command import COMMAND_NAMES, Command, CommandSequence, parse_command, parse_command_sequence

SETTLE = 1.0
"""Seconds at the start of each command that its achieved mean leaves out (the gait's slew and
the body's response), or half the command's time where it holds for less than 2 s."""


def command_schedule(command: str | None, commands: str | None, seconds: float) -> CommandSequence | None:
    """The timed sequence that --command or --commands asks for (None: neither); a UsageError
    naming the bad text for a malformed one, both at once, or an entry after the episode's end."""
    if command is not None and commands is not None:
        raise UsageError("--command and --commands: give one (a fixed command, or a timed sequence)")
    try:
        if command is not None:
            return [(0.0, parse_command(command))]
        if commands is None:
            return None
        schedule = parse_command_sequence(commands)
    except ValueError as exc:
        raise UsageError(f"--command{'s' if commands is not None else ''}: {exc}") from None
    late = [start for start, _ in schedule if start >= seconds]
    if late:
        raise UsageError(f"--commands: an entry starts at {late[0]:g} s, not before the {seconds:g} s episode ends")
    return schedule


def steering_walker(walker: Walker, policy: Path | None) -> Walker:
    """The walker in an environment that takes commands: the open-loop gait with the default
    CommandConfig; a policy only if it was trained with commands (a UsageError otherwise)."""
    if policy is None:
        return replace(walker, commands=CommandConfig())
    if not walker.takes_command:
        raise UsageError(
            f"--command/--commands: the policy {walker.label} ({policy}) was trained without commands and takes none"
        )
    return walker


class SegmentMeans:
    """Per command of a sequence, the achieved body velocity summed over its steps after SETTLE,
    over all episodes (an on_step hook of walk_episodes)."""

    def __init__(self, schedule: CommandSequence, dt: float, seconds: float) -> None:
        steps = schedule_steps(schedule, dt)
        ends = [start for start, _ in steps[1:]] + [int(round(seconds / dt))]
        self.windows = []
        for (start, _), end in zip(steps, ends):
            skip = int(round(SETTLE / dt)) if end - start >= 2 * int(round(SETTLE / dt)) else (end - start) // 2
            self.windows.append((start + skip, end))
        self.sums = np.zeros((len(steps), 3))
        self.counts = np.zeros(len(steps), dtype=int)
        self._step: dict[int, int] = {}

    def __call__(self, episode: int, info: dict) -> None:
        k = self._step.get(episode, 0)  # this step covers [k dt, (k + 1) dt)
        self._step[episode] = k + 1
        m = info["metrics"]
        for i, (start, end) in enumerate(self.windows):
            if start <= k < end:
                self.sums[i] += (m["vx"], m["vy"], m["wz"])
                self.counts[i] += 1

    def rows(self, schedule: CommandSequence) -> list[dict]:
        out = []
        for (start, command), total, count in zip(schedule, self.sums, self.counts):
            mean = (total / count).tolist() if count else [float("nan")] * 3
            out.append(
                {
                    "start": start,
                    "command": list(command),
                    "achieved": dict(zip(COMMAND_NAMES, mean)),
                    "steps": int(count),
                }
            )
        return out


def walk(
    terrain: str = "flat",
    seconds: float = 10.0,
    episodes: int = 3,
    seed: int = 0,
    randomize: bool = True,
    gif: Path | None = None,
    policy: Path | None = None,
    gui: bool = False,
    engine: str | None = None,
    command: str | None = None,
    commands: str | None = None,
) -> dict:
    """Run the zero-action gait, or the policy at `policy` (a run directory or an export), for
    `episodes` episodes of `seconds` in `engine` (default: the one the policy was trained in,
    PyBullet for the open-loop gait) and return per-episode and mean figures. With `gif`, the
    first episode is rendered to an animated GIF; with `gui`, every episode plays in the engine's
    window in real time. With `command` ('VX,VY,WZ') or `commands` ('VX,VY,WZ@T ...') the
    environment takes commands and the result gains each command's achieved mean velocity."""
    if gif is not None and gif.suffix.lower() != ".gif":
        raise UsageError(f"--gif must name a .gif file, got {gif}")
    if gif is not None and gui:
        raise UsageError("--gif and --gui: choose one (the GIF is rendered off-screen)")
    schedule = command_schedule(command, commands, seconds)
    walker = load_walker(policy)
    if schedule is not None:
        walker = steering_walker(walker, policy)
    frames: list[np.ndarray] | None = [] if gif is not None else None
    engine = engine or walker.engine
    config = walker.env_config(terrain, randomize, seconds, engine)
    means = SegmentMeans(schedule, config.control_dt, seconds) if schedule is not None else None
    path: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0)]  # the spawn pose (SpotMicroEnv.reset)

    def on_step(episode: int, info: dict) -> None:
        if means is not None:
            means(episode, info)
            if episode == 0:
                path.append((info["metrics"]["x"], info["metrics"]["y"], info["metrics"]["yaw"]))

    rows = walk_episodes(
        walker,
        terrain,
        seconds,
        episodes,
        seed,
        randomize,
        frames=frames,
        gui=gui,
        engine=engine,
        commands=schedule,
        on_step=on_step,
    )
    if gif is not None and frames:
        if schedule is not None:  # the commanded and the walked path, seen from above
            frames = with_paths(frames, schedule, path, config.control_dt, GIF_FRAME_STRIDE)
        write_gif(gif, frames, config.control_dt)
    terms = reward_term_names(config)
    per_episode = [
        {
            "seed": seed + i,
            "distance": m.distance,
            "mean_forward_velocity": m.mean_forward_velocity,
            "fell": m.fall,
            "return": m.episode_return,
            "reward_terms": m.reward_terms,
        }
        for i, m in enumerate(rows)
    ]
    summary = summarize(rows)
    result = {
        "policy": walker.label,
        "policy_path": str(policy) if policy is not None else None,
        "terrain": terrain,
        "engine": engine,
        "randomize": randomize,
        "seconds": seconds,
        "episodes": per_episode,
        "mean_distance": summary["distance"],
        "mean_forward_velocity": summary["mean_forward_velocity"],
        "falls": int(sum(m.fall for m in rows)),
        "reward_terms": {k: float(np.mean([m.reward_terms[k] for m in rows])) for k in terms},
        "gif": str(gif) if gif else None,
    }
    if schedule is not None and means is not None:
        result["commands"] = means.rows(schedule)
        result["settle_seconds"] = SETTLE
    return result


def print_walk(result: dict) -> None:
    what = "open-loop trot" if result["policy"] == OPEN_LOOP else f"policy {result['policy']} ({result['policy_path']})"
    if "commands" in result:
        what = what.replace("open-loop trot", "open-loop steered gait")
    terms = list(result["reward_terms"])
    print(
        f"{what} on {result['terrain']} terrain, {result['seconds']:g} s episodes, "
        f"randomization {'on' if result['randomize'] else 'off'}, engine {result['engine']}"
    )
    print(
        f"{'seed':>5} {'distance m':>11} {'speed m/s':>10} {'fell':>5} {'return':>8}  "
        + " ".join(f"{k:>12}" for k in terms)
    )
    for e in result["episodes"]:
        values = " ".join(f"{e['reward_terms'][k]:12.2f}" for k in terms)
        print(
            f"{e['seed']:5d} {e['distance']:11.2f} {e['mean_forward_velocity']:10.3f} "
            f"{str(e['fell']):>5} {e['return']:8.1f}  {values}"
        )
    print(
        f"mean distance {result['mean_distance']:.2f} m, mean speed {result['mean_forward_velocity']:.3f} m/s, "
        f"falls {result['falls']}/{len(result['episodes'])}"
    )
    if "commands" in result:
        print(
            f"achieved body velocity per command (mean over episodes, leaving out each command's first "
            f"{result['settle_seconds']:g} s):"
        )
        print(f"{'from s':>7} {'command vx,vy,wz':>18} {'vx m/s':>8} {'vy m/s':>8} {'wz rad/s':>9}")
        for row in result["commands"]:
            a = row["achieved"]
            print(
                f"{row['start']:7.2f} {str(Command(*row['command'])):>18} {a['vx']:8.3f} {a['vy']:8.3f} {a['wz']:9.3f}"
            )
    if result["gif"]:
        print(f"animation: {result['gif']}")
