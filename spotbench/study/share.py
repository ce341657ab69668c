"""A shareable study (StudySpec.shareable): a directory that can be committed as it fills, holding
per run its config, status, learning curve, evaluations and pickle-free export, never a pickle.

Once a run is trained and every evaluation of it is written, its final policy is exported into
RUN/export/ (spotbench.train.export, the format of `spotbench export`) and then what only resuming
or re-exporting needed is deleted: the SB3 model and observation filter (pickles), the checkpoint
with its replay buffer, the model snapshots. A pruned run still reads as finished (its
status.json says so), is never retrained or rewritten, and the report reads only what is kept.

The study directory's .gitignore (GITIGNORE) admits only the file types a study writes that
carry no code (JSON, CSV, Markdown, PNG, the report's GIFs, the export's .npz, which is read with
allow_pickle=False), so that `git add STUDY_DIR` cannot pick up a pickle, a lock or a half-written
file, even of a run still in progress.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from spotbench.deploy.bundle import SPEC_FILE as EXPORT_SPEC_FILE
from spotbench.fileio import atomic_write_text
from spotbench.train.rundir import MODEL_FILE, RunDir

EXPORT_DIR = "export"
BULK_DIRS = ("checkpoint", ".checkpoint.old", "snapshots")
"""Folders of a run that only resuming needs: the full checkpoint (model, filter, replay buffer)
and the model snapshots."""
PICKLE_SUFFIXES = (".zip", ".pkl")
"""SB3's model archives (model.zip holds pickles) and pickles (vecnormalize.pkl, replay buffers)."""

GITIGNORE = """\
# Written by `spotbench study` (spotbench/study/share.py): only files that carry no code are
# shared. Everything is ignored, then the file types a study writes are admitted again; pickles
# (model.zip, vecnormalize.pkl, replay buffers), checkpoints, snapshots, locks and half-written
# temporary files never are. `!*/` also admits runs/, which the repository's own .gitignore hides.
*
!*/
!.gitignore
!*.json
!*.csv
!*.md
!*.png
!*.gif
!*.npz
*.tmp
*.old
.lock
checkpoint/
snapshots/
tensorboard/
"""


def write_gitignore(study_dir: Path) -> Path:
    """The study directory's .gitignore (rewritten only when it differs)."""
    path = Path(study_dir) / ".gitignore"
    if not path.is_file() or path.read_text() != GITIGNORE:
        atomic_write_text(path, GITIGNORE)
    return path


def export_dir(run_dir: Path) -> Path:
    return Path(run_dir) / EXPORT_DIR


def is_exported(run_dir: Path) -> bool:
    """Whether the run's export is complete (the export is renamed into place whole)."""
    return (export_dir(run_dir) / EXPORT_SPEC_FILE).is_file()


def keeps_policy(run_dir: Path) -> bool:
    """Whether the run has a policy to evaluate: its pickle-free export, or its SB3 model."""
    return is_exported(run_dir) or (Path(run_dir) / MODEL_FILE).is_file()


def bulk(run_dir: Path) -> list[Path]:
    """What pruning deletes from a run directory, as it is now."""
    run_dir = Path(run_dir)
    found = [run_dir / name for name in BULK_DIRS if (run_dir / name).exists()]
    found += sorted(p for p in run_dir.iterdir() if p.is_file() and p.suffix in PICKLE_SUFFIXES)
    return found


def prune(run_dir: Path) -> None:
    """Delete the run's pickles and bulk; refuses before its export is complete."""
    if not is_exported(run_dir):
        raise RuntimeError(f"{run_dir} has no complete export: its model is not deleted")
    for path in bulk(run_dir):
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()


def share_run(run_dir: Path, run_name: str) -> Path:
    """Export a finished, evaluated run into RUN/export/ (naming it `run_name`, its path inside the
    study) unless that is done, then prune it; returns the export directory."""
    from spotbench.train.export import export_run

    run_dir = Path(run_dir)
    if RunDir(run_dir).state() != "finished":
        raise RuntimeError(f"{run_dir} is not a finished run: nothing to share")
    if not is_exported(run_dir):
        export_run(run_dir, export_dir(run_dir), force=True, run_name=run_name)
    prune(run_dir)
    return export_dir(run_dir)
