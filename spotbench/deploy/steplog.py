"""`robot run --log PATH`: every step of a run in one .npz file that numpy reads, and its replay.

One array per field, one row per tick (stand-up, walk and sit-down; PHASES names the codes):
  time       s since the loop started (the tick's deadline)       phase    PHASES index
  raw        (7,) IMU counts: accel x y z, temperature, gyro x y z (chip axes, as read)
  gyro       (3,) body rates, rad/s, offset removed               accel    (3,) m/s^2, body frame
  attitude   (2,) filtered roll, pitch (rad)                      contacts (4,) foot switches, nan without
  obs        the policy's observation (nan outside the walk)      action   (14,) (nan outside the walk)
  targets    (12,) joint targets (rad)                            pulses   (12,) µs on the chip after the step
  held       the command was late and not sent                    compute  s from waking to the command ready
  lateness   s from the deadline to the command ready             busy     s from waking to the writes' end
  period     s since the previous tick woke
  imu_held   the IMU read failed: the last reading stands in      write_failed  the pulse writes failed
  command    (3,) vx, vy, wz given to a steering policy this tick, after the limits (nan outside
             the walk, and for an export that takes no command)
  asked      (3,) what the command source asked this tick, before the limits (nan when not polled)
  source     who gave the command: the source's name, "stop" while a stop ramps it to zero, ""
and, once: control_dt, reason (why it stopped), gyro_bias, mount (--mount's chip -> body rotation),
level (the level rotation applied after it, spotbench.deploy.level; the identity without one), chip,
overruns, missed, retries (block transfers that needed a second try), imu_misses and
write_misses (reads and frames that failed twice, ridden out), release (how the servos were
released), release_error and oe_error (empty unless the full-off write, or the OE pin, failed);
for a steering export also command_source (the source's name), command_ranges and command_accel
(the limits: trained ranges, slew rates) and clipped_commands.
The file is written when the run ends, also when it ends by a signal or an error, under a
temporary name renamed into place (spotbench.fileio), so a reader finds the whole log or none.

`replay` puts the logged observations of the walk back through an export's controller and
compares what it does with what the robot did: the same actions and joint targets, and the same
gait phases in the observation, show that the log and the export belong together and that the
robot ran the policy it was given. A steering export is given each tick's logged command before
its observation is rebuilt, so the command segment is checked with the phases, and the gait
steers as it did on the robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.deploy.bundle import ExportError
from spotbench.deploy.controller import Controller
from spotbench.errors import UsageError
from spotbench.fileio import atomic_path

PHASES = ("stand", "walk", "sit", "dry-run")
STAND, WALK, SIT, DRY_RUN = range(len(PHASES))
REPLAY_TOLERANCE = 1e-6
"""Actions and joint targets: float64 numpy on two machines may differ in the last bits, no more."""


class StepLog:
    """Rows gathered in memory (50 Hz, ~1 kB a step: a 10 minute run is ~30 MB) and written once."""

    def __init__(self, path: Path | None = None) -> None:
        self.path = path
        self.rows: list[dict[str, Any]] = []
        self.meta: dict[str, Any] = {}

    def append(self, **row: Any) -> None:
        self.rows.append(row)

    def column(self, name: str) -> np.ndarray:
        return np.array([row[name] for row in self.rows])

    def save(self) -> None:
        if self.path is None:
            return
        arrays = {name: self.column(name) for name in (self.rows[0] if self.rows else {})}
        arrays.update({key: np.asarray(value) for key, value in self.meta.items()})
        arrays["phases"] = np.array(PHASES)
        with atomic_path(self.path) as tmp, open(tmp, "wb") as f:
            np.savez(f, allow_pickle=False, **arrays)


@dataclass(frozen=True)
class Replay:
    steps: int
    max_action_error: float
    max_target_error: float
    max_phase_error: float

    @property
    def agrees(self) -> bool:
        return max(self.max_action_error, self.max_target_error, self.max_phase_error) <= REPLAY_TOLERANCE


def read_log(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as archive:
            return {key: archive[key] for key in archive.files}
    except FileNotFoundError:
        raise UsageError(f"missing log {path}") from None
    except (ValueError, OSError, EOFError) as exc:
        raise UsageError(f"{path} is not a robot log (.npz written by robot run --log): {exc}") from None


def describe(log: dict[str, np.ndarray]) -> str:
    """One line on the logged run: why it stopped, its steps, and what the loop and the bus went
    through (a log written before a count was recorded leaves that count out)."""

    def meta(key: str) -> Any:
        return log[key].item() if key in log and log[key].ndim == 0 else None

    phases = log.get("phase", np.zeros(0))
    parts = [f"the run stopped: {meta('reason') or 'no reason recorded'}"]
    if meta("command_source"):
        parts.append(f"commands: {meta('command_source')}")
    parts.append(f"{len(phases)} steps ({int((phases == WALK).sum())} walking)")
    if "held" in log:
        parts.append(f"{int(np.sum(log['held']))} held")
    counts = [(key, meta(key)) for key in ("overruns", "missed", "retries", "imu_misses", "write_misses")]
    parts += [f"{key.replace('_', ' ')} {value}" for key, value in counts if value is not None]
    release, failed = meta("release"), meta("release_error")
    if failed:
        parts.append(f"THE RELEASE FAILED ({failed})")
    elif release:
        parts.append(f"released ({release})")
    return "; ".join(parts)


def replay(log: dict[str, np.ndarray], controller: Controller) -> Replay:
    """The walk's logged observations through `controller`, step by step from its reset."""
    missing = {"phase", "obs", "action", "targets", "control_dt"} - set(log)
    if missing:
        raise UsageError(f"the log lacks {sorted(missing)}: not written by robot run --log")
    walk = log["phase"] == WALK
    observations = log["obs"][walk]
    if not observations.size:
        raise UsageError("the log holds no walking steps to replay")
    if observations.shape[1] != controller.observation_dim or float(log["control_dt"]) != controller.control_dt:
        raise ExportError(
            f"the log's policy read {observations.shape[1]} values every {float(log['control_dt'])} s; "
            f"this export reads {controller.observation_dim} every {controller.control_dt} s: not the export it ran"
        )
    commands: np.ndarray | list[None] = [None] * len(observations)
    if controller.takes_command:
        if "command" not in log:
            raise UsageError("the log records no commands: it was not written by a steering run of this export")
        commands = log["command"][walk]
    controller.reset()
    action = target = phase = 0.0
    for obs, command, logged_action, logged_target in zip(
        observations, commands, log["action"][walk], log["targets"][walk]
    ):
        if command is not None:
            controller.set_command(command)
        own = controller.observation(**controller.readings(obs))
        phase = max(phase, float(np.abs(own - obs).max()))
        q = controller.step(obs)
        action = max(action, float(np.abs(controller.last_action - logged_action).max()))
        target = max(target, float(np.abs(q - logged_target).max()))
    return Replay(len(observations), action, target, phase)
