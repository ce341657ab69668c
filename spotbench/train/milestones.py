"""Milestones: the policy a shorter run would have ended with, kept on the way by a longer one.

A run with budget B and milestones (m1, m2, ...) saves, as it passes each m, the model and
observation filter that a run of budget m would have finished with, as a run directory of its
own under RUN/milestones/<m>/ (config.json with total_steps m, status.json finished with its env
steps, model.zip, vecnormalize.pkl), so that the study evaluates and exports it exactly like a
finished run (evaluate_run, share_run). The budget study (study/spec.py, preset "budget") uses
this to judge the paper's claims at 300 k, 1 M, 2 M and 4 M env steps from one 4 M run per seed.

"The policy a run of budget m ends with" is where each algorithm's learn loop stops (SB3 and
sb3-contrib: `while num_timesteps < target`): the model after the first update that takes the
step count to the target or past it, the target being m itself for SAC and PPO, and m less one
worst-case update (minus one step) for ARS, whose budget is never exceeded (train/runner.py).
That model is the one there at the start of the next update, which SB3 announces to callbacks
as on_rollout_start (after PPO's and SAC's train(), after ARS's weight update); saving reads
the weights and the filter only, never a random number generator, so a run with milestones
trains exactly as one without (tests/test_milestones.py checks the final weights).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

from stable_baselines3.common.callbacks import BaseCallback

from spotbench.fileio import write_json
from spotbench.machine import cpu_record
from spotbench.train.policies import save_policy
from spotbench.train.rundir import RunDir

if TYPE_CHECKING:
    from spotbench.train.curve import LearningCurve
    from spotbench.train.spec import TrainSpec

MILESTONES_DIR = "milestones"


def milestone_dir(run_dir: Path, steps: int) -> Path:
    """Where a run keeps the policy of its milestone at `steps` env steps."""
    return Path(run_dir) / MILESTONES_DIR / str(steps)


def milestone_target(spec: TrainSpec, steps: int) -> int:
    """The step count at which a run of budget `steps` stops starting updates (see the module)."""
    from spotbench.train.hyperparams import ARSParams
    from spotbench.train.spec import ars_update_cost

    if isinstance(spec.params, ARSParams):
        return steps - (ars_update_cost(spec.params, spec.config) - 1)
    return steps


class MilestoneSaver(BaseCallback):
    """Saves each milestone's policy as a finished run directory the moment the run passes it."""

    def __init__(self, spec: TrainSpec, run: RunDir, curve: LearningCurve) -> None:
        super().__init__()
        self.spec, self.run, self.curve = spec, run, curve
        self.pending = [m for m in spec.milestones if not RunDir(milestone_dir(run.path, m)).state() == "finished"]

    def _on_training_start(self) -> None:
        # Resumed past a milestone that is not on disk: its model is gone with the process that
        # passed it, and the checkpoint's is a later one; the run goes on without it.
        n = int(self.model.num_timesteps)
        self.pending = [m for m in self.pending if n == 0 or milestone_target(self.spec, m) > n]

    def _on_rollout_start(self) -> None:
        n = int(self.model.num_timesteps)
        while self.pending and n >= milestone_target(self.spec, self.pending[0]):
            self._save(self.pending.pop(0), n)

    def _on_step(self) -> bool:
        return True

    def _save(self, steps: int, env_steps: int) -> None:
        """The milestone's run directory, written under a temporary name and renamed whole."""
        final = milestone_dir(self.run.path, steps)
        tmp = final.parent / f".{steps}.{os.getpid()}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        save_policy(self.model, tmp)
        write_json(
            tmp / "config.json", {**self.spec.record(), "total_steps": steps, "milestone_of": self.spec.total_steps}
        )
        status = {"state": "finished", "env_steps": env_steps, "wall_s": self.curve.wall(), "cpu": cpu_record()}
        write_json(tmp / "status.json", status)
        shutil.rmtree(final, ignore_errors=True)
        tmp.rename(final)
