"""Which seeds are for what: the one place that says it.

Training uses the run's own seed (0, 1, ... in a study). Every evaluation draws its episodes from a
block of seeds that no training run uses, one block per purpose, so that no two kinds of
measurement share episodes by accident and none shares them with training:

- LEARNING_CURVE: the evaluations during training (learning curves, checkpoints), and the
  open-loop baseline each curve row carries;
- HELD_OUT: final paired comparisons against the open-loop gait (scripts/learning_check.py,
  scripts/ablation.py), never seen during training or by its curves;
- STUDY: the study's post-training evaluation across scenarios (`spotbench evaluate`);
- SIM2SIM: a policy and the open-loop gait in both physics engines (`spotbench sim2sim`), the same
  seeds in each (one seed draws the same ground, physics and noise in PyBullet and in MuJoCo);
- STRESS: a policy and the open-loop gait under the stress suite's perturbations beyond training
  (`spotbench stress`), the same seeds at every level of every family, so that each level is
  paired with the nominal and with the gait.
- TRACKING: a steering policy and the commanded open-loop gait on the named commands of
  spotbench.evaluate.tracking, each command on the same seeds, so that their tracking errors pair.
"""

from __future__ import annotations

LEARNING_CURVE = 1_000_000
HELD_OUT = 2_000_000
STUDY = 3_000_000
SIM2SIM = 4_000_000
STRESS = 5_000_000
TRACKING = 6_000_000


def block(base: int, episodes: int) -> list[int]:
    """The first `episodes` seeds of a block."""
    return [base + i for i in range(episodes)]
