"""Watching a policy walk: the open-loop gait or a trained policy, for `spotbench walk`, its GIFs
and PyBullet's window, and the report's strip of gaits.

A trained policy is given as a pickle-free export (`spotbench export`: controller.json,
arrays.npz, servos.json), as a study run whose export sits in RUN/export, or as a finished run
directory (config.json, model.zip). It always walks through spotbench.deploy's numpy Controller:
a run directory is exported on the fly into a temporary folder (train/export.py, which checks the
numpy policy against the SB3 model to 1e-5 before it writes), so that a run and its export walk
identically, bit for bit, on the same seed; `spotbench evaluate` runs the SB3 model itself.

The simulated robot is configured from the export: its sensing (contacts, joint readings, last
action), gait parameters and control period, on the terrain and randomization asked for, with
the horizon set by the episode length, in the physics engine asked for or else the one the policy
was trained in (the export's source, or the run's config.json; PyBullet where neither says).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import gymnasium as gym
import numpy as np

from spotbench.deploy.bundle import SPEC_FILE as EXPORT_SPEC_FILE
from spotbench.deploy.controller import Controller, gait_config
from spotbench.envs.config import CommandConfig, EnvConfig, run_engine, scenario
from spotbench.envs.rollout import EpisodeMetrics, Policy, open_loop_policy, run_episode
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.fileio import atomic_path, read_json
from spotbench.gait.command import COMMAND_DIM, Command, CommandSequence
from spotbench.sim.config import DEFAULT_ENGINE

OPEN_LOOP = "open-loop gait"
GIF_FRAME_STRIDE = 2
"""Every second control step becomes a frame: 25 frames/s at the 50 Hz control rate."""


@dataclass(frozen=True)
class Walker:
    """A policy to watch, and what the simulated robot must be to run it."""

    label: str
    """'open-loop gait', or what the export says of its source ('ars flat-contact seed 0')."""
    policy: Policy
    contact_sensing: bool = True
    joint_observations: bool = False
    last_action_observation: bool = False
    controller: Controller | None = None
    engine: str = DEFAULT_ENGINE
    """The physics engine the policy was trained in (spotbench.sim.config.ENGINES)."""
    commands: CommandConfig | None = None
    """A steering policy's commands (its export's), None for a policy that takes none."""

    @property
    def takes_command(self) -> bool:
        return self.commands is not None

    def env_config(
        self, terrain: str = "flat", randomize: bool = True, seconds: float | None = None, engine: str | None = None
    ) -> EnvConfig:
        """The environment this policy walks in, on `terrain`, for episodes of `seconds`, in
        `engine` (default: the one it was trained in)."""
        overrides: dict[str, object] = {}
        if self.controller is not None:
            overrides = {"gait": gait_config(self.controller.spec["gait"]), "control_dt": self.controller.control_dt}
        if self.commands is not None:
            overrides.update(commands=True, command_config=self.commands)
        try:
            config = scenario(
                terrain,
                contact_sensing=self.contact_sensing,
                randomize=randomize,
                joint_observations=self.joint_observations,
                last_action_observation=self.last_action_observation,
                engine=engine or self.engine,
                **overrides,
            )
        except ValueError as exc:  # a control period that is no multiple of the physics step
            raise UsageError(f"the policy {self.label} cannot run in this simulator: {exc}") from None
        if seconds is not None:
            config = replace(config, horizon=max(1, int(round(seconds / config.control_dt))))
        return config


def command_config(values: dict[str, object]) -> CommandConfig:
    """A steering export's CommandConfig (dataclasses.asdict's record, lists for tuples); a
    one-line error for one this spotbench cannot read."""
    try:
        return CommandConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise UsageError(f"the export's commands are not this spotbench's: {exc}") from None


def open_loop(contact_sensing: bool = True, engine: str = DEFAULT_ENGINE) -> Walker:
    """The zero action: the nominal Bezier trot (the sensing changes only what noise is drawn)."""
    return Walker(OPEN_LOOP, open_loop_policy(), contact_sensing=contact_sensing, engine=engine)


def from_controller(controller: Controller, engine: str | None = None) -> Walker:
    """The export's policy; `engine`, where known otherwise, is the one it was trained in (default:
    what the export's source says, else PyBullet)."""
    source = controller.spec.get("source", {})
    label = " ".join(str(source[k]) for k in ("algo", "scenario") if k in source) or "exported policy"
    if "seed" in source:
        label += f" seed {source['seed']}"
    segments = {s["name"] for s in controller.spec["observation"]["segments"]}
    return Walker(
        label,
        controller.act,
        contact_sensing="contacts" in segments,
        joint_observations="joint_angles" in segments,
        last_action_observation="last_action" in segments,
        controller=controller,
        engine=str(engine or source.get("engine") or DEFAULT_ENGINE),
        commands=command_config(controller.spec["commands"]) if controller.takes_command else None,
    )


def load_walker(path: Path | str | None) -> Walker:
    """The open-loop gait (None), or the policy at `path`: an export directory, a study run with
    its export in RUN/export, or a finished run directory (exported on the fly)."""
    if path is None:
        return open_loop()
    path = Path(path)
    if not path.is_dir():
        raise UsageError(
            f"--policy {path}: no such directory (a run directory or an export made by `spotbench export`)"
        )
    for candidate in (path, path / "export"):
        if (candidate / EXPORT_SPEC_FILE).is_file():
            engine = None
            if candidate != path and (path / "config.json").is_file():  # a study run: its config says
                engine = run_engine(read_json(path / "config.json", what="a run's config.json"), path / "config.json")
            return from_controller(Controller.load(candidate), engine)
    if not (path / "config.json").is_file():
        raise UsageError(
            f"--policy {path}: neither an export (controller.json) nor a run directory (config.json, model.zip)"
        )
    from spotbench.train.export import export_run

    with tempfile.TemporaryDirectory(prefix="spotbench-walk-") as tmp:
        return from_controller(Controller.load(export_run(path, Path(tmp) / "export")))


def check_display() -> None:
    """A one-line error where PyBullet's window cannot open: PyBullet itself ends the process
    (exit status 1, "cannot connect to X server") when X is not there, so it is asked first."""
    if not sys.platform.startswith("linux"):
        return
    display = os.environ.get("DISPLAY")
    if not display:
        raise UsageError(
            "--gui needs a display, and DISPLAY is not set (run on a desktop or with ssh -X; or use --gif)"
        )
    library = ctypes.util.find_library("X11")
    if library is None:
        raise UsageError("--gui needs the X11 library (libX11), which is not installed here; use --gif")
    x11 = ctypes.CDLL(library)
    x11.XOpenDisplay.restype = ctypes.c_void_p
    x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    handle = x11.XOpenDisplay(display.encode())
    if not handle:
        raise UsageError(f"--gui: cannot connect to the X display {display!r} (DISPLAY); use --gif instead")
    x11.XCloseDisplay(handle)


def _real_time(env: SpotMicroEnv, policy: Policy) -> Policy:
    """The policy, paced to the control period, with PyBullet's camera following the robot."""
    clock = {"next": time.perf_counter()}

    def act(obs: np.ndarray) -> np.ndarray:
        env.render()
        clock["next"] += env.dt
        delay = clock["next"] - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        else:
            clock["next"] = time.perf_counter()
        return policy(obs)

    return act


def walk_episodes(
    walker: Walker,
    terrain: str = "flat",
    seconds: float = 10.0,
    episodes: int = 3,
    seed: int = 0,
    randomize: bool = True,
    frames: list[np.ndarray] | None = None,
    gui: bool = False,
    engine: str | None = None,
    commands: CommandSequence | None = None,
    on_step: Callable[[int, dict], None] | None = None,
) -> list[EpisodeMetrics]:
    """`episodes` episodes of `seconds` on seeds seed, seed+1, ..., in `engine` (default: the one
    the policy was trained in); with `frames`, the first episode's images (every
    GIF_FRAME_STRIDE-th step); with `gui`, in the engine's window, in real time. With `commands`
    (a timed sequence, spotbench.gait.command; the walker's environment must take commands),
    every episode follows it (`scheduled`); `on_step(episode, info)` sees every step's info."""
    if gui:
        check_display()
    config = walker.env_config(terrain, randomize, seconds, engine)
    mode = "human" if gui else ("rgb_array" if frames is not None else None)
    try:
        env = SpotMicroEnv(config=config, render_mode=mode)
    except Exception as exc:  # pybullet.error: the GUI server did not start
        if gui:
            raise UsageError(f"--gui: PyBullet could not open its window ({exc}); use --gif instead") from None
        raise
    if walker.controller is not None and env.observation_space.shape != (walker.controller.observation_dim,):
        env.close()
        raise UsageError(
            f"the policy {walker.label} reads {walker.controller.observation_dim} values; "
            f"this simulator gives {env.observation_space.shape[0]}"
        )
    rows = []
    try:
        for i in range(episodes):
            policy = _real_time(env, walker.policy) if gui else walker.policy
            if frames is not None and i == 0:
                policy = _filmed(env, policy, frames)
            options = None
            if commands is not None:
                policy, options = scheduled(env, policy, commands), {"command": commands[0][1]}
            hook = None if on_step is None else functools.partial(on_step, i)
            rows.append(run_episode(env, policy, seed=seed + i, options=options, on_step=hook))
    finally:
        env.close()
    return rows


def schedule_steps(schedule: CommandSequence, dt: float) -> list[tuple[int, Command]]:
    """(control step, command) of a timed sequence: each entry starts at the step nearest to its
    time, the first at step 0."""
    return [(int(round(start / dt)), command) for start, command in schedule]


def scheduled(env: gym.Env, policy: Policy, schedule: CommandSequence) -> Policy:
    """The policy, with the environment's command set from `schedule` (spotbench.gait.command) as
    the episode goes: before step k (k = round(t / dt) of an entry at t s) the env's set_command
    gets the entry's command, and the observation handed to the policy for that step carries it
    already (its last COMMAND_DIM values, clipped to their bounds as the env clips them), as
    when the env itself draws a new command: the policy and the gait see it from the same step.
    The first entry is the reset's: reset with options={"command": schedule[0][1]}. One wrapper
    per episode (it counts steps)."""
    target = env.unwrapped
    if not isinstance(target, SpotMicroEnv) or not isinstance(target.observation_space, gym.spaces.Box):
        raise TypeError(f"a command schedule needs a SpotMicroEnv, got {type(target).__name__}")
    starts = dict(schedule_steps(schedule, target.dt)[1:])
    low, high = target.observation_space.low[-COMMAND_DIM:], target.observation_space.high[-COMMAND_DIM:]
    count = [0]

    def act(obs: np.ndarray) -> np.ndarray:
        command = starts.get(count[0])
        if command is not None:
            target.set_command(command)
            obs = np.array(obs, copy=True)
            obs[-COMMAND_DIM:] = np.clip(np.array(command, dtype=obs.dtype), low, high)
        count[0] += 1
        return policy(obs)

    return act


def _filmed(env: SpotMicroEnv, policy: Policy, frames: list[np.ndarray]) -> Policy:
    """The policy, rendering the robot before every GIF_FRAME_STRIDE-th step into `frames`."""
    count = [0]

    def act(obs: np.ndarray) -> np.ndarray:
        if count[0] % GIF_FRAME_STRIDE == 0:
            frames.append(env.render())
        count[0] += 1
        return policy(obs)

    return act


def write_gif(path: Path, frames: list[np.ndarray], control_dt: float = 0.02) -> Path:
    """Frames (one per GIF_FRAME_STRIDE control steps) as a looping GIF, written atomically."""
    import imageio.v3 as iio

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise UsageError(f"--gif must name a .gif file, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        iio.imwrite(
            tmp, np.stack(frames), extension=".gif", duration=int(round(1000 * control_dt * GIF_FRAME_STRIDE)), loop=0
        )
    return path


def policy_gif(
    path: Path,
    policy: Path | str | Walker | None = None,
    seed: int = 0,
    terrain: str = "flat",
    seconds: float = 4.0,
    randomize: bool = True,
) -> Path:
    """A GIF of one episode of `policy` (a Walker, a path as load_walker takes, or None for the
    open-loop gait) on `seed`: what the report's strip of gaits shows."""
    walker = policy if isinstance(policy, Walker) else load_walker(policy)
    frames: list[np.ndarray] = []
    walk_episodes(walker, terrain, seconds, episodes=1, seed=seed, randomize=randomize, frames=frames)
    return write_gif(path, frames, walker.env_config(terrain, randomize).control_dt)
