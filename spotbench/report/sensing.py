"""What contact sensing is worth: the same algorithm trained with and without the four foot
contacts on the same terrain, paired seed by seed (issue #29), and the paper's claim that PPO
suffers most without them.

A pair is seed k of ALGO in TERRAIN-contact and seed k of ALGO in TERRAIN-no-contact, each scored
on its own scenario's randomized evaluation: the same evaluation seeds, so the same ground, physics
draws and noise (the open-loop gait, which reads no observation, scores the same in both). The
difference d_k = return with contacts - return without is what the four readings bought that
run pair; its IQM over the pairs, with a stratified-bootstrap 95 % CI, is the value of contact
sensing to the algorithm on that terrain. Pairing by seed index removes nothing of the training
runs' own spread (they are independent runs); it is the pairing of the evaluation episodes that
makes d precise.

The claim. The paper (section 5.4): on uneven terrain "PPO exhibits substantial performance
degradation ..., particularly when contact information is unavailable". Read as: on rough
ground, removing contact sensing costs PPO more return than it costs ARS or SAC, i.e. PPO's d is
the largest; judged like the other claims (report/claims.py): from P(PPO's d > other's d), with
leave-one-out, only where every algorithm has MIN_SEEDS_FOR_VERDICT pairs.
"""

from __future__ import annotations

from pathlib import Path

from spotbench.report.aggregate import Estimate
from spotbench.report.budget import budget_note
from spotbench.report.claims import ClaimRow, leave_one_out, verdict
from spotbench.report.data import StudyData, own_condition
from spotbench.report.markdown import fmt, fmt_estimate, fmt_probability, table
from spotbench.report.provenance import different_code
from spotbench.report.stats import iqm, iqm_ci, probability_of_improvement, probability_of_improvement_ci
from spotbench.scenarios import TERRAINS, scenario_name

PAPER_CLAIM = "PPO degrades most without contact sensing (on rough ground)"
PAPER_NUMBERS = "PPO's largest degradation (Fig. 5)"
CLAIMED = "ppo"
CLAIM_TERRAIN = "rough"


def sensed_terrains(data: StudyData) -> list[str]:
    """The terrains the study trained with and without contact sensing."""
    return [
        t
        for t in TERRAINS
        if scenario_name(t, "contact") in data.scenarios and scenario_name(t, "no-contact") in data.scenarios
    ]


def paired_differences(data: StudyData, algo: str, terrain: str) -> list[tuple[int, float]]:
    """(seed, return with contacts - return without) of each seed trained in both scenarios."""
    with_it, without = (scenario_name(terrain, s) for s in ("contact", "no-contact"))
    a = dict(data.seed_scores(algo, with_it, own_condition(with_it), "return_mean"))
    b = dict(data.seed_scores(algo, without, own_condition(without), "return_mean"))
    return [(seed, a[seed] - b[seed]) for seed in sorted(a.keys() & b.keys())]


def contact_worth(data: StudyData, algo: str, terrain: str) -> Estimate:
    """The IQM over seed pairs of what contact sensing adds to `algo`'s return on `terrain`."""
    d = [v for _, v in paired_differences(data, algo, terrain)]
    return Estimate(iqm(d), *iqm_ci([d]))


def contact_section(data: StudyData, out: Path) -> list[str]:
    """The report's section: one row per algorithm and terrain; nothing when the study did not
    train both sensings on any terrain."""
    terrains = sensed_terrains(data)
    if not terrains:
        return []
    rows = []
    for terrain in terrains:
        with_it, without = (scenario_name(terrain, s) for s in ("contact", "no-contact"))
        for algo in data.spec.algos:
            pairs = paired_differences(data, algo, terrain)
            x = [data.scores(algo, with_it, own_condition(with_it), "return_mean")]
            y = [data.scores(algo, without, own_condition(without), "return_mean")]
            p = fmt_probability(probability_of_improvement(x, y), *probability_of_improvement_ci(x, y))
            rows.append([terrain, algo.upper(), str(len(pairs)), fmt_estimate(contact_worth(data, algo, terrain)), p])
        gait = data.open_loop_score(with_it, own_condition(with_it), "return_mean") - data.open_loop_score(
            without, own_condition(without), "return_mean"
        )
        rows.append([terrain, "open-loop gait", "—", fmt(gait), "—"])
    return [
        "## What contact sensing is worth (the same algorithm with and without it)",
        "",
        "Return (Σ eq. 5 reward per episode) with the four foot contacts in the observation minus without, seed k "
        "against seed k, each run on its own scenario's randomized evaluation (the same evaluation seeds: the same "
        "ground, physics and noise); the IQM over the pairs with its 95 % bootstrap CI, and P(with contacts better "
        "than without) over the runs. The open-loop gait reads no observation, so its difference is the check that "
        "the two scenarios' episodes are the same.",
        "",
        *table(["terrain", "policy", "seed pairs", "return with - without contacts", "P(with > without)"], rows),
    ]


def contact_claim(data: StudyData) -> ClaimRow | None:
    """The paper's claim that PPO loses most without contact sensing on rough ground, judged; None
    when the study did not train rough ground with and without contacts."""
    if CLAIM_TERRAIN not in sensed_terrains(data) or CLAIMED not in data.spec.algos:
        return None
    algos = data.spec.algos
    seeded = {a: [paired_differences(data, a, CLAIM_TERRAIN)] for a in algos}
    others = [a for a in algos if a != CLAIMED]
    values = {a: [[v for _, v in seeded[a][0]]] for a in algos}
    ours = "IQM return lost without contacts (rough ground): " + ", ".join(
        f"{a.upper()} {fmt(contact_worth(data, a, CLAIM_TERRAIN).value)}" for a in algos
    )
    if not values[CLAIMED][0] or not all(values[a][0] for a in others):
        return ClaimRow(
            PAPER_CLAIM, PAPER_NUMBERS, ours + " (not every algorithm has a seed pair yet)", (), "no data", ""
        )
    texts, intervals = [], []
    for other in others:
        low, high = probability_of_improvement_ci(values[CLAIMED], values[other])
        p = probability_of_improvement(values[CLAIMED], values[other])
        texts.append(f"P({CLAIMED.upper()} loses more than {other.upper()}) = {fmt_probability(p, low, high)}")
        intervals.append((low, high))
    result = verdict(intervals, min(len(v[0]) for v in values.values()))
    scenarios = [scenario_name(CLAIM_TERRAIN, s) for s in ("contact", "no-contact")]
    reason = different_code(data, algos, scenarios)
    if reason is not None:
        result = f"no verdict: not one code ({reason})"
    elif result in ("supported", "contradicted"):
        result += leave_one_out(seeded, CLAIMED, others, 1.0, [f"{CLAIM_TERRAIN} pairs"], result)
    return ClaimRow(PAPER_CLAIM, PAPER_NUMBERS, ours, tuple(texts), result, budget_note(data, algos, scenarios))
