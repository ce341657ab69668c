"""The names of the paper's scenarios and of evaluation conditions, at the bottom layer so that the
env, the evaluator, the study and the report (which must not load PyBullet) share one spelling.

A scenario is what a policy trains in, '<terrain>-<sensing>' ('flat-contact', 'rough-no-contact');
an evaluation condition adds the physics, '<scenario>-<randomized|nominal>', and names the
evaluation file `eval/<condition>.json`.
"""

from __future__ import annotations

TERRAINS = ("flat", "rough")
SENSING = ("contact", "no-contact")


def scenario_name(terrain: str, sensing: str) -> str:
    """'flat-contact', 'rough-no-contact', ...: how runs and reports name a scenario."""
    return f"{terrain}-{sensing}"


def parse_scenario(name: str) -> tuple[str, str]:
    """Inverse of scenario_name; raises ValueError naming the bad scenario."""
    terrain, _, sensing = name.partition("-")
    if terrain not in TERRAINS or sensing not in SENSING:
        raise ValueError(f"unknown scenario {name!r}: expected <{'|'.join(TERRAINS)}>-<{'|'.join(SENSING)}>")
    return terrain, sensing


def paper_order(name: str) -> tuple[int, int]:
    """A sort key that puts scenarios in the order of the paper's Figure 2 panels: flat-contact,
    flat-no-contact, rough-contact, rough-no-contact."""
    terrain, sensing = parse_scenario(name)
    return TERRAINS.index(terrain), SENSING.index(sensing)


def other_terrain(terrain: str) -> str:
    """The terrain a policy did not train on (Figure 5's transfer condition)."""
    return TERRAINS[1 - TERRAINS.index(terrain)]


def condition_name(terrain: str, sensing: str, randomize: bool) -> str:
    """'flat-contact-randomized', 'rough-no-contact-nominal', ...: one evaluation condition."""
    return f"{scenario_name(terrain, sensing)}-{'randomized' if randomize else 'nominal'}"


def evaluation_conditions(scenario: str) -> tuple[tuple[str, str, bool], ...]:
    """(terrain, sensing, randomize) of each condition a study evaluates a policy of `scenario`
    in: its own terrain randomized and nominal, and the other terrain randomized (Figure 5)."""
    terrain, sensing = parse_scenario(scenario)
    return (terrain, sensing, True), (terrain, sensing, False), (other_terrain(terrain), sensing, True)
