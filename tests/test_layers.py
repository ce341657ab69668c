"""DESIGN.md's layers, read from the source: every import statement of every module of spotbench/
(ast: those inside functions and under TYPE_CHECKING count too), so that a lazy import that
breaks a rule fails here, not on the robot or in a report.

Layers, lowest first: robot < gait < sim < envs < train < evaluate < study < report < commands,
and cli.py on top. deploy/ is the robot side: above robot and gait, below train (the export
writes its bundle, the rehearsal in evaluate/ drives it through the simulator, reports read its
bundles), beside sim/ and envs/, which neither import it nor are imported by it. The bottom
modules (spotbench/*.py but cli.py and __init__.py: JSON, atomic writes, scenario names, seeds...)
import only each other and are importable from anywhere. robot/, gait/, deploy/ and the bottom
modules, what runs on the robot, import no simulator and no training library; only sim/ names an
engine. A deliberate exception is listed, with its reason, in EXCEPTIONS.
"""

from __future__ import annotations

import ast
import fnmatch
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "spotbench"
ORDER = ("robot", "gait", "sim", "envs", "train", "evaluate", "study", "report", "commands")
"""The layered packages, lowest first: each may import those before it (deploy/ apart)."""
DEPLOY = "deploy"
DEPLOY_IMPORTS = frozenset({"robot", "gait", DEPLOY})
"""The layers deploy/ may import (and the bottom modules)."""
DEPLOY_IMPORTED_FROM = "train"
"""The lowest layer that may import deploy/: train/ and every layer above it."""
CLI = "cli"
"""spotbench/cli.py, above commands/."""
BOTTOM = "bottom"
PACKAGE_ITSELF = "spotbench"
"""spotbench/__init__.py's layer: importable from anywhere, as every import of a module runs it."""
ROOT_PACKAGE = "spotbench/__init__.py"
ENGINES = frozenset({"pybullet", "pybullet_data", "pybullet_utils", "mujoco"})
"""Only sim/ imports an engine: nothing above it knows which one runs."""
SIMULATION_AND_TRAINING = ENGINES | {"torch", "stable_baselines3", "sb3_contrib", "gymnasium"}
"""What the robot side never imports."""
ROBOT_SIDE_LIBRARIES = {
    "robot": frozenset({"numpy"}),
    "gait": frozenset({"numpy"}),
    DEPLOY: frozenset({"numpy", "smbus2"}),
    BOTTOM: frozenset({"numpy"}),  # the robot side imports them
    PACKAGE_ITSELF: frozenset({"numpy"}),  # the package itself, which every import of one of its modules runs
}
"""The only libraries beyond Python's own that the robot side imports (pure numpy; smbus2 for
the I2C bus)."""
EXCEPTIONS = {
    (ROOT_PACKAGE, "gymnasium"): "importing the package registers the Gymnasium environment "
    "(DESIGN.md's `import spotbench`), inside try/except ImportError: on the robot, without Gymnasium, it "
    "imports nothing",
    (ROOT_PACKAGE, "spotbench.envs"): "the registration's max_episode_steps (EnvConfig.horizon), under the same "
    "guard: only where Gymnasium is installed",
    ("spotbench/deploy/*.py", "gpiod"): "the foot switches and the servos' output enable on the Raspberry Pi's GPIO "
    "header (deploy/gpio.py), imported only when a run asks for them (import_gpiod); DESIGN.md's 'numpy and smbus2 "
    "only' predates them",
}
"""(a module's path from the repository root, a glob; the module, or package, it imports) -> why
it is allowed."""


@dataclass(frozen=True)
class Import:
    path: str
    """The importing module's path from the repository root."""
    line: int
    name: str
    """The imported module, absolute ('spotbench.sim.world', 'numpy.linalg')."""


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _submodule(name: str) -> str | None:
    """`name` if it is a module or package of spotbench, else None (a function, a class...)."""
    where = ROOT / Path(*name.split("."))
    return name if where.with_suffix(".py").is_file() or (where / "__init__.py").is_file() else None


def imports(path: Path, source: str | None = None) -> list[Import]:
    """Every import in the module at `path` (its own text, or `source`), relative ones resolved."""
    tree = ast.parse(path.read_text() if source is None else source)
    module = module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    where = path.relative_to(ROOT).as_posix()
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [Import(where, node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            names = {name}
            if name.split(".")[0] == "spotbench":  # `from spotbench import fileio` imports spotbench.fileio
                names = {_submodule(f"{name}.{alias.name}") or name for alias in node.names}
            found += [Import(where, node.lineno, n) for n in sorted(names)]
    return found


def layer(module: str) -> str:
    """The layer of a spotbench module: a layered package's name, deploy, cli, bottom, or 'spotbench'
    for the package itself."""
    parts = module.split(".")
    if parts == ["spotbench"]:
        return PACKAGE_ITSELF
    if parts[1] in (*ORDER, DEPLOY):
        return parts[1]
    return CLI if parts[1] == CLI else BOTTOM


def may_import(importer: str, imported: str) -> bool:
    """Whether a module of layer `importer` may import one of layer `imported`."""
    if importer == imported or imported == PACKAGE_ITSELF or importer == CLI:
        return True  # the package itself runs before any of its modules anyway
    if importer == BOTTOM or imported == CLI:
        return False
    if imported == BOTTOM:
        return True
    if importer == DEPLOY:
        return imported in DEPLOY_IMPORTS
    if imported == DEPLOY:
        return importer in ORDER and ORDER.index(importer) >= ORDER.index(DEPLOY_IMPORTED_FROM)
    if importer == PACKAGE_ITSELF:
        return False
    return ORDER.index(imported) <= ORDER.index(importer)


def _covers(exception: tuple[str, str], found: Import) -> bool:
    path, name = exception
    return fnmatch.fnmatch(found.path, path) and (found.name == name or found.name.startswith(name + "."))


def excepted(found: Import) -> bool:
    return any(_covers(exception, found) for exception in EXCEPTIONS)


def violations(path: Path, source: str | None = None) -> list[str]:
    """What breaks a rule in the module at `path` (its own text, or `source`), one line each."""
    importer = layer(module_name(path))
    bad = []
    for found in imports(path, source):
        top = found.name.split(".")[0]
        at = f"{found.path}:{found.line} imports {found.name}"
        if excepted(found):
            continue
        if top == "spotbench":
            imported = layer(found.name)
            if not may_import(importer, imported):
                bad.append(f"{at}: {importer} may not import {imported} (DESIGN.md's layers, this file's docstring)")
        elif top in ENGINES and importer != "sim":
            bad.append(f"{at}: only sim/ imports an engine")
        elif importer in ROBOT_SIDE_LIBRARIES and top not in sys.stdlib_module_names:
            if top in SIMULATION_AND_TRAINING:
                bad.append(f"{at}: {importer} runs on the robot, which has no simulator and no training stack")
            elif top not in ROBOT_SIDE_LIBRARIES[importer]:
                allowed = ", ".join(sorted(ROBOT_SIDE_LIBRARIES[importer]))
                bad.append(f"{at}: {importer} runs on the robot and imports only {allowed} beyond Python's own")
    return bad


def modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_every_package_of_spotbench_has_a_place_in_the_layers():
    packages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    assert packages == {*ORDER, DEPLOY}, (
        f"packages without a layer here: {sorted(packages - {*ORDER, DEPLOY})}; "
        f"layers without a package: {sorted({*ORDER, DEPLOY} - packages)}"
    )


def test_no_module_imports_against_the_layers():
    bad = [line for path in modules() for line in violations(path)]
    assert not bad, "\n".join(bad)


def test_every_exception_is_still_needed():
    found = [i for path in modules() for i in imports(path)]
    used = {exception for exception in EXCEPTIONS if any(_covers(exception, i) for i in found)}
    assert used == set(EXCEPTIONS), f"exceptions no module needs any more: {sorted(set(EXCEPTIONS) - used)}"


@pytest.mark.parametrize(
    ("module", "source", "complaint"),
    [
        ("spotbench/gait/new.py", "def f():\n    import pybullet\n", "only sim/ imports an engine"),
        ("spotbench/robot/new.py", "def f():\n    from torch import nn\n", "no simulator and no training stack"),
        ("spotbench/deploy/new.py", "import scipy.signal\n", "imports only numpy, smbus2"),
        ("spotbench/deploy/new.py", "from spotbench.sim.config import SimConfig\n", "deploy may not import sim"),
        ("spotbench/deploy/new.py", "from spotbench.evaluate import rehearsal\n", "deploy may not import evaluate"),
        ("spotbench/envs/new.py", "from spotbench.deploy import bundle\n", "envs may not import deploy"),
        ("spotbench/gait/new.py", "from ..sim import world\n", "gait may not import sim"),
        ("spotbench/train/new.py", "from spotbench import report\n", "train may not import report"),
        ("spotbench/study/new.py", "from spotbench.commands.options import duration_s\n", "may not import commands"),
        ("spotbench/commands/new.py", "from spotbench.cli import main\n", "commands may not import cli"),
        ("spotbench/steering.py", "from spotbench.sim.config import SimConfig\n", "bottom may not import sim"),
        ("spotbench/seeds.py", "from .envs import config\n", "bottom may not import envs"),
        ("spotbench/train/new.py", "if TYPE_CHECKING:\n    import mujoco\n", "only sim/ imports an engine"),
    ],
)
def test_the_rules_catch_what_they_forbid(module, source, complaint):
    found = violations(ROOT / module, source)
    assert len(found) == 1 and complaint in found[0], found


def test_the_rules_allow_what_the_layers_allow():
    allowed = {
        "spotbench/evaluate/new.py": "from spotbench.deploy.controller import Controller\n",  # the rehearsal
        "spotbench/deploy/new.py": "import numpy\nfrom spotbench.gait import bezier\nfrom spotbench import fileio\n",
        "spotbench/sim/new.py": "def f():\n    import pybullet\n    from ..robot import spec\n",
        "spotbench/report/new.py": "from spotbench.study.layout import run_dir\nfrom spotbench.seeds import STUDY\n",
        "spotbench/cli.py": "from spotbench.commands import walk\n",
    }
    for module, source in allowed.items():
        assert violations(ROOT / module, source) == [], module
