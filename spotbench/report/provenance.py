"""One code, or no verdict: whether the runs a comparison uses were made by the same code, from
the commit and fingerprints each run's config.json records (spotbench/train/fingerprint.py).

Runs are comparable when they share one env fingerprint (the environment behaved the same) and,
per algorithm, one trainer fingerprint (the same resolved hyperparameters, precision and
libraries). A run that records no fingerprint (made before spotbench recorded one) is never
assumed to match. Commits are listed, not compared: a commit that changed only documentation
changes no fingerprint, and a dirty tree is any code.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from spotbench.report.data import Provenance, StudyData
from spotbench.report.markdown import table

Key = tuple[str, str, int]


def describe(keys: Iterable[Key]) -> str:
    """'ARS flat-contact seeds 0, 1, 3; SAC rough-no-contact seed 2': runs, grouped."""
    groups: dict[tuple[str, str], list[int]] = {}
    for algo, scenario, seed in sorted(keys):
        groups.setdefault((algo, scenario), []).append(seed)
    return "; ".join(
        f"{'open-loop gait' if algo == 'open-loop' else algo.upper()} {scenario}"
        + ("" if algo == "open-loop" else f" seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}")
        for (algo, scenario), seeds in groups.items()
    )


def _runs(data: StudyData, algos: Sequence[str], scenarios: Sequence[str]) -> dict[Key, Provenance]:
    return {k: run.provenance for k, run in data.runs.items() if k[0] in algos and k[1] in scenarios}


def by_value(provenances: dict[Key, Provenance], attribute: str) -> dict[str | None, list[Key]]:
    """Runs grouped by one attribute of their provenance (None: not recorded)."""
    out: dict[str | None, list[Key]] = {}
    for key, prov in sorted(provenances.items()):
        out.setdefault(getattr(prov, attribute), []).append(key)
    return out


def different_code(data: StudyData, algos: Sequence[str], scenarios: Sequence[str]) -> str | None:
    """None when the finished runs of `algos` in `scenarios` were made by one code; otherwise why
    not, in words (the reason a comparison of them gets no verdict)."""
    runs = _runs(data, algos, scenarios)
    env = by_value(runs, "env")
    if None in env:
        return f"{describe(env[None])} record{'s' if len(env[None]) == 1 else ''} no env fingerprint"
    if len(env) > 1:
        return f"the runs have {len(env)} different env fingerprints"
    for algo in algos:
        trainer = by_value({k: p for k, p in runs.items() if k[0] == algo}, "trainer")
        if None in trainer:
            return f"{describe(trainer[None])} record{'s' if len(trainer[None]) == 1 else ''} no trainer fingerprint"
        if len(trainer) > 1:
            return f"the runs of {algo.upper()} have {len(trainer)} different trainer fingerprints"
    return None


def evaluation_code(what: str, provenances: dict[Key, Provenance], data: StudyData) -> str:
    """One line on the code that computed a section's evaluation results (stress.json, sim2sim.json:
    made after their runs, by whatever code was checked out then): their commits, and whether the
    env fingerprint each records is the runs' own. One that is not measures another simulation."""
    env = by_value(provenances, "env")
    runs_env = shared_env_fingerprint(data)
    if all(p.commit is None and p.env is None for p in provenances.values()):
        return f"{what}: made before evaluation results recorded their code."
    line = f"{what} computed at {commits(provenances.values())}"
    other = foreign_evaluations(provenances, data)
    if runs_env is None:
        line += "; the runs share no env fingerprint to compare theirs with"
    elif other:
        line += (
            "; **with another env fingerprint than the runs'** ("
            + "; ".join(f"`{value}`: {describe(keys)}" for value, keys in by_value(other, "env").items())
            + "): those measure another simulation, and the section's claims get no verdict"
        )
    elif any(value is not None for value in env):
        line += f"; those that record one have the runs' env fingerprint `{runs_env}`"
    if None in env:
        line += f"; {len(env[None])} made before evaluation results recorded their code"
    return line + "."


def foreign_evaluations(provenances: dict[Key, Provenance], data: StudyData) -> dict[Key, Provenance]:
    """The evaluation results recording an env fingerprint other than the one the runs share:
    computed in another simulation than the runs were trained and judged in (none when the runs
    share no fingerprint, which different_code already refuses)."""
    runs_env = shared_env_fingerprint(data)
    if runs_env is None:
        return {}
    return {key: p for key, p in provenances.items() if p.env is not None and p.env != runs_env}


def shared_env_fingerprint(data: StudyData) -> str | None:
    """The env fingerprint the study's runs share, where they share one (None otherwise)."""
    env = by_value(_runs(data, data.spec.algos, data.scenarios), "env")
    return next(iter(env)) if len(env) == 1 else None


def code_lines(data: StudyData) -> list[str]:
    """The report's account of the code behind the study: a table of fingerprints and commits per
    policy, and what it means for the verdicts."""
    rows = []
    runs = _runs(data, data.spec.algos, data.scenarios)
    for algo in data.spec.algos:
        mine = {k: p for k, p in runs.items() if k[0] == algo}
        if not mine:
            continue
        rows.append(
            [
                algo.upper(),
                str(len(mine)),
                _values(by_value(mine, "env")),
                _values(by_value(mine, "trainer")),
                commits(mine.values()),
            ]
        )
    references = {
        ("open-loop", sc, 0): p
        for sc, p in data.open_loop_provenance.items()
        if data.open_loop.get(sc) or sc in data.open_loop_tracking
    }
    if references:
        rows.append(
            [
                "open-loop gait",
                str(len(references)),
                _values(by_value(references, "env")),
                "— (no training)",
                commits(references.values()),
            ]
        )
    env_all = by_value({**runs, **references}, "env")
    lines = [
        "## One code: commits and fingerprints",
        "",
        "Each run records the commit it was trained at and two fingerprints of what decides its results "
        "(spotbench/train/fingerprint.py): *env*, a hash of fixed seeded open-loop episodes on flat and rough "
        "terrain with randomized physics (observations, rewards, reward terms), and *trainer*, a hash of the "
        "algorithm's resolved hyperparameters (precision included) and library versions. Runs are compared only "
        "when they share one env fingerprint and, per algorithm, one trainer fingerprint; a comparison across "
        "runs that do not gets no verdict.",
        "",
        *table(["policy", "runs", "env fingerprint", "trainer fingerprint", "commits"], rows),
    ]
    if None in env_all:
        lines.append(f"- Without an env fingerprint (made before spotbench recorded one): {describe(env_all[None])}.")
    if len([v for v in env_all if v is not None]) > 1 or (None not in env_all and len(env_all) > 1):
        lines.append(
            "- The runs do NOT share one env fingerprint: "
            + "; ".join(f"`{v}`: {describe(keys)}" for v, keys in env_all.items() if v is not None)
            + "."
        )
    for algo in data.spec.algos:
        trainer = by_value({k: p for k, p in runs.items() if k[0] == algo}, "trainer")
        if len(trainer) > 1 or None in trainer:
            lines.append(
                f"- The runs of {algo.upper()} do NOT share one trainer fingerprint: "
                + "; ".join(
                    f"`{v}`: {describe(keys)}" if v else f"none: {describe(keys)}" for v, keys in trainer.items()
                )
                + "."
            )
    reason = different_code(data, data.spec.algos, data.scenarios)
    if reason is None:
        env_value = shared_env_fingerprint(data)
        lines.append(
            f"- All {len(runs)} runs share one env fingerprint (`{env_value}`) and each algorithm's runs one trainer "
            "fingerprint: the verdicts below compare runs of one code."
            + (
                ""
                if set(env_all) == {env_value}
                else " The open-loop references' env fingerprint is not theirs (see above): read the comparisons "
                "with the gait with care."
            )
        )
    else:
        lines.append(f"- Not one code ({reason}): comparisons across those runs get no verdict.")
    return [*lines, ""]


def _values(groups: dict[str | None, list[Key]]) -> str:
    if list(groups) == [None]:
        return "not recorded"
    return ", ".join(
        (f"`{v}`" if v is not None else "not recorded") + (f" ({len(keys)})" if len(groups) > 1 else "")
        for v, keys in groups.items()
    )


def commits(provenances: Iterable[Provenance]) -> str:
    """The commit the runs were trained at, or each of several with how many runs it trained."""
    counts: dict[str, int] = {}
    for prov in provenances:
        counts[prov.commit_label] = counts.get(prov.commit_label, 0) + 1
    if len(counts) == 1:
        return next(iter(counts))
    return ", ".join(f"{label} ({n})" for label, n in sorted(counts.items()))
