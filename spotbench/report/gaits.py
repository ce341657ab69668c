"""The report's strip of gaits: per training scenario, a GIF of the open-loop gait beside one of
each algorithm's best run (its highest mean return in its own scenario, randomized), every one on
the same evaluation seed and terrain, so that a reader sees the gaits the tables describe.

Only runs that keep a pickle-free export (a shareable study's RUN/export, spotbench/study/share.py)
are shown; a study without any leaves the section out. A GIF is rendered once and kept while its
policy, seed and length stay the same (gaits/index.json records what each one shows).
"""

from __future__ import annotations

import json
from pathlib import Path

from spotbench.fileio import write_json
from spotbench.report.data import StudyData
from spotbench.report.markdown import table
from spotbench.report.policies import best_exports
from spotbench.scenarios import parse_scenario
from spotbench.seeds import STUDY, block
from spotbench.sim.config import DEFAULT_ENGINE

GAITS_DIR = "gaits"
SECONDS = 3.0
"""At most; no longer than the study's episodes."""
SEED = block(STUDY, 1)[0]
"""The first evaluation seed: terrain, physics draw and sensor noise that every policy met."""


def _render(
    out: Path, name: str, export: Path | None, terrain: str, sensing: str, seconds: float, engine: str, index: dict
) -> str:
    """gaits/NAME.gif, rendered unless index says it already shows this policy; its relative path."""
    from spotbench.deploy.bundle import SPEC_FILE

    path = out / GAITS_DIR / f"{name}.gif"
    policy = None if export is None else json.loads((export / SPEC_FILE).read_text())["arrays"]["sha256"]
    key = {"policy": policy, "terrain": terrain, "sensing": sensing, "seed": SEED, "seconds": seconds}
    if engine != DEFAULT_ENGINE:  # as before engines: the keys of a PyBullet study's GIFs stay the same
        key["engine"] = engine
    if index.get(name) != key or not path.is_file():
        from spotbench.evaluate.watch import open_loop, policy_gif

        walker = open_loop(sensing == "contact", engine) if export is None else export
        policy_gif(path, walker, seed=SEED, terrain=terrain, seconds=seconds)
        index[name] = key
    return f"{GAITS_DIR}/{path.name}"


def gait_strip(data: StudyData, out: Path) -> list[str]:
    """The section's Markdown (nothing when no run of the study has an export)."""
    strips = {scenario: best_exports(data, scenario) for scenario in data.scenarios}
    if not any(strips.values()):
        return []
    from spotbench.envs.config import EnvConfig

    seconds = min(SECONDS, data.spec.horizon * EnvConfig.control_dt)
    index_path = out / GAITS_DIR / "index.json"
    index = json.loads(index_path.read_text()) if index_path.is_file() else {}
    lines = [
        "## Gaits",
        "",
        f"One {seconds:g} s episode on evaluation seed {SEED} (randomized physics), on the scenario's terrain, of the "
        "open-loop gait and of each algorithm's best run (highest mean return in its own scenario), walked from its "
        f"pickle-free export: `spotbench walk --policy RUN_DIR --seed {SEED} --seconds {seconds:g} --gif FILE` "
        "makes any other.",
        "",
    ]
    for scenario, best in strips.items():
        if not best:
            continue
        terrain, sensing = parse_scenario(scenario)
        header = ["open-loop gait"] + [
            f"{algo.upper()} seed {seed} (return {value:.1f})" for algo, (seed, value, _) in best.items()
        ]
        engine = data.spec.engine  # the study's: its runs trained there, the gait is shown there
        cells = [_render(out, f"{scenario}-open-loop", None, terrain, sensing, seconds, engine, index)]
        cells += [
            _render(out, f"{scenario}-{algo}", export, terrain, sensing, seconds, engine, index)
            for algo, (_, _, export) in best.items()
        ]
        lines += [f"**{scenario}**", ""]
        lines += table(header, [[f"![{h}]({c})" for h, c in zip(header, cells)]])
    write_json(index_path, index)
    return lines
