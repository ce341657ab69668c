"""Where a study keeps its files, and reading the study-level ones. No training or PyBullet here:
the report reads a study through this module and nothing heavier.

    study.json                          the spec (what ran, with which budgets)
    timing.json                         {"sessions": [{"wall_s": ..., "cores": ...}, ...]}
    runs/<algo>/<scenario>/seed<k>/     one training run each (train/rundir.py), with its eval/;
                                        in a shareable study its export/ instead of its pickles
    open-loop/<scenario>/eval/          the reference gait, evaluated the same way
    open-loop/<scenario>/config.json    the code that evaluated it (commit, env fingerprint)
    .gitignore                          a shareable study's: no pickle, lock or partial write in git
                                        (study/share.py)
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from spotbench.errors import UsageError
from spotbench.fileio import read_json, write_json
from spotbench.study.spec import StudySpec

SPEC_FILE = "study.json"
TIMING_FILE = "timing.json"


def run_dir(study_dir: Path, algo: str, scenario: str, seed: int) -> Path:
    return Path(study_dir) / "runs" / algo / scenario / f"seed{seed}"


def open_loop_dir(study_dir: Path, scenario: str) -> Path:
    return Path(study_dir) / "open-loop" / scenario


def load_spec(study_dir: Path) -> StudySpec:
    """The spec a study directory was made with; a one-line error when there is none or it is not
    one."""
    path = Path(study_dir) / SPEC_FILE
    if not path.is_file():
        raise UsageError(f"{study_dir} is not a study directory (no {SPEC_FILE})")
    return StudySpec.from_dict(read_json(path, what=f"a study's {SPEC_FILE}"), str(path))


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _sessions(path: Path) -> list[dict[str, float]]:
    if not path.exists():
        return []
    sessions = read_json(path, keys=("sessions",), what=f"a study's {TIMING_FILE}")["sessions"]
    if not isinstance(sessions, list) or not all(isinstance(s, dict) and _is_number(s.get("wall_s")) for s in sessions):
        raise UsageError(f"corrupt file {path}: 'sessions' must be a list of objects with a numeric 'wall_s'")
    return sessions


class Session(NamedTuple):
    """One session that worked on the study and recorded itself in timing.json (a session killed
    outright records nothing)."""

    wall_s: float
    cores: int | None
    """None in a record that did not say."""


def sessions(study_dir: Path) -> list[Session]:
    """The study's recorded sessions, oldest first; empty when none was recorded."""
    return [
        Session(float(s["wall_s"]), int(s["cores"]) if _is_number(s.get("cores")) else None)
        for s in _sessions(Path(study_dir) / TIMING_FILE)
    ]


def record_session(study_dir: Path, wall_s: float, cores: int) -> None:
    """Append one session's wall time to timing.json (refusing, not overwriting, a corrupt one)."""
    path = Path(study_dir) / TIMING_FILE
    write_json(path, {"sessions": [*_sessions(path), {"wall_s": wall_s, "cores": cores}]})
