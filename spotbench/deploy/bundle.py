"""The export format: everything the robot needs from a run, and nothing that runs code when read.

An export directory holds
    controller.json   observation layout, action semantics, gait and IK parameters, control period,
                      the policy's layers and output squashing, the observation normalizer's
                      constants, versions and the source run; arrays are named by their key
    arrays.npz        the policy's weights and the normalizer's statistics, read with
                      allow_pickle=False: a pickle (or an object array inside the archive) is refused
    servos.json       the servo calibration, edited per robot (spotbench.deploy.calibration)
controller.json holds the SHA-256 of arrays.npz, so an array file that does not belong to it is
refused before numpy reads it. Python's pickle, which SB3's model.zip and VecNormalize files use,
appears nowhere: loading a shared policy can only load numbers.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from spotbench.errors import UsageError

FORMAT = "spotbench-controller"
FORMAT_VERSION = 1
SPEC_FILE = "controller.json"
ARRAYS_FILE = "arrays.npz"
CALIBRATION_FILE = "servos.json"
LEVEL_FILE = "imu.json"
"""The IMU's level calibration, written by `spotbench robot level` (spotbench.deploy.level)."""
ROBOT_FILES = (CALIBRATION_FILE, LEVEL_FILE)
"""The files in an export that describe the robot, not the policy: replacing an export (export
--force) keeps them, so that a new policy runs on the calibration the robot already has."""


class ExportError(UsageError):
    """An export directory or calibration file that cannot be used; the message names the file."""


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_export(
    out: Path, spec: dict[str, Any], arrays: dict[str, np.ndarray], calibration: dict[str, Any], force: bool = False
) -> Path:
    """Write an export directory in full under a temporary name, then rename it into place, so
    that `out` is either absent, the old export, or the complete new one. An export it replaces
    passes on its ROBOT_FILES (the servo and IMU calibration), `calibration` being only the
    template for a robot not calibrated yet."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out} is a file, not a directory to export into")
    if out.exists() and any(out.iterdir()) and not force:
        raise UsageError(f"{out} already exists: choose another --out or pass --force to replace it")
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    np.savez(
        tmp / ARRAYS_FILE,
        allow_pickle=False,
        **{k: np.ascontiguousarray(v, dtype=np.float64) for k, v in arrays.items()},
    )
    spec = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        **spec,
        "arrays": {"file": ARRAYS_FILE, "sha256": sha256(tmp / ARRAYS_FILE)},
    }
    (tmp / SPEC_FILE).write_text(json.dumps(spec, indent=2) + "\n")
    (tmp / CALIBRATION_FILE).write_text(json.dumps(calibration, indent=2) + "\n")
    for name in kept_on_replace(out):
        shutil.copyfile(out / name, tmp / name)
    old = out.with_name(f".{out.name}.{os.getpid()}.old")
    if out.exists():
        out.rename(old)
    tmp.rename(out)
    shutil.rmtree(old, ignore_errors=True)
    return out


def kept_on_replace(out: Path) -> list[str]:
    """The ROBOT_FILES an existing export at `out` holds, which replacing it keeps."""
    return [name for name in ROBOT_FILES if (Path(out) / name).is_file()]


def read_json(path: Path) -> Any:
    """A JSON file, or an ExportError naming it (missing, not text, not JSON)."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ExportError(f"missing file {path}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ExportError(f"{path} is not a JSON file: {exc}") from None


def read_export(directory: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """controller.json and the arrays it names, checked: the format, the arrays' hash, plain
    floating-point arrays only (never a pickle)."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ExportError(f"{directory} is not an export directory (made by `spotbench export`)")
    spec = read_json(directory / SPEC_FILE)
    if not isinstance(spec, dict) or spec.get("format") != FORMAT:
        raise ExportError(f"{directory / SPEC_FILE} is not a spotbench controller file (format {FORMAT!r} expected)")
    if spec.get("format_version") != FORMAT_VERSION:
        raise ExportError(
            f"{directory / SPEC_FILE} has format version {spec.get('format_version')!r}; "
            f"this spotbench reads version {FORMAT_VERSION}"
        )
    path = directory / str(spec["arrays"]["file"])
    if not path.is_file():
        raise ExportError(f"missing file {path}")
    if sha256(path) != spec["arrays"]["sha256"]:
        raise ExportError(
            f"{path} does not match the SHA-256 in {SPEC_FILE}: refusing an array file that was replaced or edited"
        )
    return spec, load_arrays(path)


def load_arrays(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an .npz archive; pickled data of any kind is refused, never unpickled."""
    try:
        archive = np.load(path, allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ValueError("a single array, not an .npz archive")
        with archive:
            arrays = {key: archive[key] for key in archive.files}
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        reason = " ".join(str(exc).split())
        raise ExportError(f"{path} is not a plain array archive (pickled data is refused): {reason}") from None
    for key, value in arrays.items():
        if not np.issubdtype(value.dtype, np.floating):
            raise ExportError(f"{path}: array {key!r} has dtype {value.dtype}, expected floating point")
    return arrays
