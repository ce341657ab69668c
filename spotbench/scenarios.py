"""The names of the paper's scenarios and of evaluation conditions, at the bottom layer so that the
env, the evaluator, the study and the report (which must not load PyBullet) share one spelling.

A scenario is what a policy trains in, '<terrain>-<sensing>' ('flat-contact', 'rough-no-contact');
a steering scenario (issue 41: the environment asks for a velocity command, docs/steering.md)
adds '-steer' ('flat-no-contact-steer'). An evaluation condition adds the physics,
'<scenario>-<randomized|nominal>', and names the evaluation file `eval/<condition>.json`.

`parse_scenario` keeps its two values (terrain, sensing) for every scenario, steering or not;
`is_steering` tells the two apart, and `scenario_parts` gives all three.
"""

from __future__ import annotations

from typing import NamedTuple

TERRAINS = ("flat", "rough")
SENSING = ("contact", "no-contact")
STEER = "steer"
"""The suffix of a steering scenario's name."""


def scenario_name(terrain: str, sensing: str, steer: bool = False) -> str:
    """'flat-contact', 'rough-no-contact', 'flat-no-contact-steer', ...: how runs and reports name
    a scenario."""
    return f"{terrain}-{sensing}-{STEER}" if steer else f"{terrain}-{sensing}"


def scenario_parts(name: str) -> tuple[str, str, bool]:
    """(terrain, sensing, steer) of a scenario name; raises ValueError naming the bad scenario."""
    terrain, _, rest = name.partition("-")
    steer = rest.endswith(f"-{STEER}")
    sensing = rest[: -len(STEER) - 1] if steer else rest
    if terrain not in TERRAINS or sensing not in SENSING:
        raise ValueError(f"unknown scenario {name!r}: expected <{'|'.join(TERRAINS)}>-<{'|'.join(SENSING)}>[-{STEER}]")
    return terrain, sensing, steer


def parse_scenario(name: str) -> tuple[str, str]:
    """Inverse of scenario_name: (terrain, sensing), for a steering scenario too (is_steering
    says which); raises ValueError naming the bad scenario."""
    terrain, sensing, _ = scenario_parts(name)
    return terrain, sensing


def is_steering(name: str) -> bool:
    """Whether a scenario asks for velocity commands ('...-steer'); ValueError for a bad name."""
    return scenario_parts(name)[2]


def paper_order(name: str) -> tuple[int, int, int]:
    """A sort key that puts scenarios in the order of the paper's Figure 2 panels: flat-contact,
    flat-no-contact, rough-contact, rough-no-contact; steering scenarios after them, likewise."""
    terrain, sensing, steer = scenario_parts(name)
    return int(steer), TERRAINS.index(terrain), SENSING.index(sensing)


def other_terrain(terrain: str) -> str:
    """The terrain a policy did not train on (Figure 5's transfer condition); given a scenario
    name, that scenario on the other terrain, its sensing and steering kept."""
    if terrain in TERRAINS:
        return TERRAINS[1 - TERRAINS.index(terrain)]
    own, sensing, steer = scenario_parts(terrain)
    return scenario_name(other_terrain(own), sensing, steer)


def condition_name(terrain: str, sensing: str, randomize: bool, steer: bool = False) -> str:
    """'flat-contact-randomized', 'rough-no-contact-nominal', 'flat-contact-steer-randomized', ...:
    one evaluation condition."""
    return f"{scenario_name(terrain, sensing, steer)}-{'randomized' if randomize else 'nominal'}"


class Condition(NamedTuple):
    """One condition a policy is evaluated in: a terrain, a sensing, nominal or randomized
    physics, and whether the environment asks for commands (kept so that a steering policy is
    evaluated in an environment that gives it its command)."""

    terrain: str
    sensing: str
    randomize: bool
    steer: bool = False

    @property
    def name(self) -> str:
        """condition_name of this condition, the stem of its evaluation file."""
        return condition_name(self.terrain, self.sensing, self.randomize, self.steer)


def evaluation_conditions(scenario: str) -> tuple[Condition, ...]:
    """Each condition a study evaluates a policy of `scenario` in: its own terrain randomized and
    nominal, and the other terrain randomized (Figure 5); a steering scenario's keep its steer."""
    terrain, sensing, steer = scenario_parts(scenario)
    return (
        Condition(terrain, sensing, True, steer),
        Condition(terrain, sensing, False, steer),
        Condition(other_terrain(terrain), sensing, True, steer),
    )
