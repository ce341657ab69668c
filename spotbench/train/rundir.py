"""A run directory: its files, written so that a kill at any moment loses at most the work since
the last checkpoint, and never leaves a half-written file.

    config.json           everything needed to reproduce the run (versions included)
    baseline.json         the open-loop gait on the evaluation seeds (the curve's reference)
    learning_curve.csv    one row per evaluation
    checkpoint/           latest full checkpoint: model, normalizer, replay buffer, state.json
    snapshots/            model-only snapshots (SAC: every 8192 steps, Table 1)
    model.zip             the final model (and vecnormalize.pkl for ARS)
    status.json           {"state": "running"}, then {"state": "finished", "env_steps": ..., "wall_s":
                          training and learning-curve time, resumed parts summed, "cpu": the CPU
                          that finished it (machine.cpu_record(): model, vendor, flags; absent in
                          runs made before, without "vendor" in those made before it was kept)}
"""

from __future__ import annotations

import csv
import io
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from spotbench.errors import UsageError
from spotbench.fileio import atomic_write_text, read_json, write_json

MODEL_FILE = "model.zip"
"""The final SB3 model (spotbench.train.policies loads it); here, where nothing loads torch."""
NORMALIZER_FILE = "vecnormalize.pkl"
CURVE_FIELDS = ("env_steps", "wall_s", "return_mean", "return_std", "distance_mean", "fall_rate", "baseline_return")


class RunDir:
    """Paths and small-file I/O of one training run."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.config = self.path / "config.json"
        self.status = self.path / "status.json"
        self.curve = self.path / "learning_curve.csv"
        self.baseline = self.path / "baseline.json"
        self.checkpoint = self.path / "checkpoint"
        self.snapshots = self.path / "snapshots"

    def state(self) -> str:
        """'new' (nothing there), 'finished', or 'interrupted'."""
        if self.path.exists() and not self.path.is_dir():
            raise UsageError(f"{self.path} is a file, not a run directory")
        if not self.path.exists() or not any(self.path.iterdir()):
            return "new"
        if self.status.is_file():
            try:
                status = read_json(self.status)
            except UsageError:  # an unreadable status is not a finished run
                status = None
            if isinstance(status, dict) and status.get("state") == "finished":
                return "finished"
        return "interrupted"

    def curve_rows(self) -> list[dict[str, float]]:
        """The learning curve so far (empty when none was written); a one-line error when the file
        is not a learning curve."""
        if not self.curve.is_file():
            return []
        try:
            with open(self.curve, newline="", encoding="utf-8") as f:
                reader = csv.DictReader(f)
                if reader.fieldnames is not None and not set(CURVE_FIELDS) <= set(reader.fieldnames):
                    raise UsageError(
                        f"{self.curve} is not a learning curve: its columns are not {', '.join(CURVE_FIELDS)}"
                    )
                return [{k: float(row[k]) for k in CURVE_FIELDS} for row in reader]
        except (ValueError, TypeError, UnicodeDecodeError, csv.Error) as exc:
            raise UsageError(f"corrupt file {self.curve}: {exc}") from None

    def write_curve(self, rows: list[dict[str, float]]) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=CURVE_FIELDS, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _fmt(row[k]) for k in CURVE_FIELDS})
        atomic_write_text(self.curve, buf.getvalue())

    def save_checkpoint(self, save: Callable[[Path], None], state: dict[str, Any]) -> None:
        """Write a full checkpoint into a fresh folder, then swap it in with renames."""
        tmp = self.path / f".checkpoint.{os.getpid()}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        save(tmp)
        write_json(tmp / "state.json", state)
        old = self.path / ".checkpoint.old"
        shutil.rmtree(old, ignore_errors=True)
        if self.checkpoint.exists():
            self.checkpoint.rename(old)
        tmp.rename(self.checkpoint)
        shutil.rmtree(old, ignore_errors=True)

    def checkpoint_state(self) -> dict[str, Any] | None:
        path = self.checkpoint / "state.json"
        if not path.is_file():
            old = self.path / ".checkpoint.old"  # killed between the two renames
            if (old / "state.json").is_file():
                old.rename(self.checkpoint)
            else:
                return None
        return read_json(self.checkpoint / "state.json", keys=("env_steps", "wall_s"), what="a checkpoint's state.json")


def _fmt(value: float) -> str:
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else repr(float(value))
