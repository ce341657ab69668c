"""Reading JSON and writing files atomically: the one place every layer does it.

Reads fail with a one-line UsageError that names the file and what is wrong with it (missing,
empty, not JSON, not the kind of file expected), never a traceback. Writes go to a temporary
name in the same directory and are renamed over the target (os.replace), so a reader or a kill
at any moment sees the old file or the new one, never half of one.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from spotbench.errors import UsageError


def read_json(path: Path, keys: Iterable[str] = (), what: str = "") -> Any:
    """The JSON value in `path`. With `keys`, it must be an object holding every one of them;
    `what` names the expected kind of file in the error ("a run's config.json")."""
    path = Path(path)
    kind = f" ({what})" if what else ""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"missing file {path}{kind}") from None
    except IsADirectoryError:
        raise UsageError(f"{path} is a directory, expected a JSON file{kind}") from None
    except UnicodeDecodeError:
        raise UsageError(f"corrupt file {path}: not UTF-8 text{kind}") from None
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror}") from None
    if not text.strip():
        raise UsageError(f"empty file {path}{kind}")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"corrupt file {path}: not JSON ({exc.msg} at line {exc.lineno}){kind}") from None
    required = list(keys)
    if required:
        if not isinstance(data, dict):
            raise UsageError(f"{path} holds a JSON {type(data).__name__}, expected an object{kind}")
        absent = [k for k in required if k not in data]
        if absent:
            raise UsageError(f"{path} has no {', '.join(repr(k) for k in absent)}: not {what or 'the file expected'}")
    return data


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside `path` to write to; renamed over `path` when the block succeeds,
    deleted when it fails. For writers that want a file name (savefig, imageio)."""
    path = Path(path)
    blocking = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        raise UsageError(f"cannot write {path}: {blocking} is a file, not a directory")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror}") from None
    if path.is_dir():
        raise UsageError(f"cannot write {path}: it is a directory")
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: Path, text: str) -> None:
    """Write `text` (UTF-8) to `path` atomically, fsynced before the rename."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def write_json(path: Path, data: Any) -> None:
    """`data` as indented, key-sorted JSON, written atomically."""
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")
