"""The learning curve: every `eval_every` env steps, the deterministic policy on the curve seeds
(a row of learning_curve.csv) and a full checkpoint; the progress bar between."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from spotbench.envs.rollout import evaluate_policy, summarize
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.train.policies import policy_from_model, save_policy
from spotbench.train.rundir import RunDir


class LearningCurve(BaseCallback):
    """Every `eval_every` steps: evaluate the deterministic policy (a curve row) and write a full
    checkpoint; drives the progress bar between."""

    def __init__(
        self,
        run: RunDir,
        algo: str,
        eval_env: SpotMicroEnv,
        seeds: list[int],
        eval_every: int,
        baseline: float,
        rows: list,
        wall_offset: float,
        bar: Any,
    ) -> None:
        super().__init__()
        self.run, self.algo, self.eval_env, self.seeds = run, algo, eval_env, seeds
        self.eval_every, self.baseline, self.rows = eval_every, baseline, rows
        self.wall_offset, self.started = wall_offset, time.perf_counter()
        self.bar = bar
        last = rows[-1]["env_steps"] if rows else -1
        self.next_eval = 0 if last < 0 else (int(last) // eval_every + 1) * eval_every
        self.shown = 0
        self._last_fingerprint: bytes | None = None
        self._last_summary: dict[str, float] = {}

    def wall(self) -> float:
        return self.wall_offset + time.perf_counter() - self.started

    def _fingerprint(self, normalizer: VecNormalize | None) -> bytes:
        """What the deterministic policy depends on: its weights (and observation filter)."""
        parts = [p.detach().cpu().numpy().tobytes() for p in self.model.policy.parameters()]
        if normalizer is not None:
            parts += [normalizer.obs_rms.mean.tobytes(), normalizer.obs_rms.var.tobytes()]
        return b"".join(parts)

    def evaluate(self) -> None:
        n = int(self.model.num_timesteps)
        normalizer = self.model.get_vec_normalize_env()
        fingerprint = self._fingerprint(normalizer)
        if fingerprint == self._last_fingerprint:
            # ARS changes its policy once per update: between updates the curve is flat, and
            # re-running the same deterministic episodes would only repeat the last numbers.
            summary = self._last_summary
        else:
            frozen = _frozen_copy(normalizer) if normalizer is not None else None
            summary = summarize(evaluate_policy(self.eval_env, policy_from_model(self.model, frozen), self.seeds))
            self._last_fingerprint, self._last_summary = fingerprint, summary
        self.rows.append(
            {
                "env_steps": n,
                "wall_s": self.wall(),
                "return_mean": summary["return_mean"],
                "return_std": summary["return_std"],
                "distance_mean": summary["distance"],
                "fall_rate": summary["fall_rate"],
                "baseline_return": self.baseline,
            }
        )
        self.run.write_curve(self.rows)

        def save(folder: Path) -> None:
            save_policy(self.model, folder)
            if self.algo == "sac":
                self.model.save_replay_buffer(folder / "replay_buffer.pkl")

        self.run.save_checkpoint(save, {"env_steps": n, "wall_s": self.wall()})
        if self.bar is not None:
            self.bar.set_postfix_str(f"eval return {summary['return_mean']:.1f} (open loop {self.baseline:.1f})")

    def _on_step(self) -> bool:
        n = int(self.model.num_timesteps)
        if self.bar is not None and n > self.shown:
            self.bar.update(n - self.shown)
            self.shown = n
        if n >= self.next_eval:
            self.evaluate()
            while self.next_eval <= n:
                self.next_eval += self.eval_every
        return True


def _frozen_copy(normalizer: VecNormalize) -> VecNormalize:
    import copy

    venv = normalizer.venv
    normalizer.venv = None  # type: ignore[assignment]
    try:
        frozen = copy.deepcopy(normalizer)
    finally:
        normalizer.venv = venv
    frozen.training = False
    return frozen
