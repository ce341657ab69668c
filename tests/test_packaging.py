"""Installing only what a side needs: the package requires numpy alone (what the robot runs), the
simulator and the training stack are extras, the robot side runs with nothing else importable,
and a command run without its extra ends with one line naming it."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from email.parser import Parser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SIM = {"pybullet", "mujoco", "gymnasium", "matplotlib", "scipy", "imageio", "tqdm"}
TRAINING = {"torch", "stable-baselines3", "sb3-contrib"}


def _name(requirement: str) -> str:
    return re.split(r"[\s\[<>=!~;]", requirement, maxsplit=1)[0].lower().replace("_", "-")


@pytest.fixture(scope="module")
def metadata(tmp_path_factory) -> dict[str | None, list[str]]:
    """The wheel's Requires-Dist by extra (None: unconditional), from setuptools' own metadata
    hook run on a copy of the project (the checkout is left alone)."""
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "spotbench", src / "spotbench", ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path_factory.mktemp("meta")
    code = (
        f"import sys; from setuptools import build_meta as b; print(b.prepare_metadata_for_build_wheel({str(out)!r}))"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=src, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    info = Parser().parsestr((out / done.stdout.split()[-1] / "METADATA").read_text())
    by_extra: dict[str | None, list[str]] = {}
    for line in info.get_all("Requires-Dist") or []:
        requirement, _, marker = line.partition(";")
        extra = re.search(r"extra\s*==\s*\"([^\"]+)\"", marker)
        by_extra.setdefault(extra.group(1) if extra else None, []).append(requirement.strip())
    assert set(info.get_all("Provides-Extra")) == set(by_extra) - {None}
    return by_extra


def _closure(metadata: dict[str | None, list[str]], extras: set[str]) -> set[str]:
    """The distributions an install of spotbench[extras] asks for by name (spotbench[...] inside
    an extra followed)."""
    names, todo, seen = {_name(r) for r in metadata[None]}, list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for requirement in metadata[extra]:
            if _name(requirement) == "spotbench":
                todo += re.search(r"\[(.*)\]", requirement).group(1).split(",")
            else:
                names.add(_name(requirement))
    return names


def test_the_package_needs_numpy_and_the_robot_install_only_adds_smbus2(metadata):
    assert [_name(r) for r in metadata[None]] == ["numpy"]
    assert _closure(metadata, {"robot"}) == {"numpy", "smbus2"}
    assert _closure(metadata, {"sim"}) == {"numpy"} | SIM
    assert _closure(metadata, {"train"}) == {"numpy"} | SIM | TRAINING
    assert _closure(metadata, {"all"}) >= SIM | TRAINING | {"ray", "smbus2"}


def test_make_setup_installs_every_extra_and_constraints_pin_all_of_it(metadata):
    assert '-e ".[dev]"' in (ROOT / "Makefile").read_text()
    installed = _closure(metadata, {"dev"})
    assert installed >= _closure(metadata, {"all"})
    pinned = {
        _name(line): line.split("==", 1)[1]
        for line in (ROOT / "constraints.txt").read_text().splitlines()
        if "==" in line and not line.startswith("#")
    }
    assert not installed - set(pinned), f"not pinned in constraints.txt: {sorted(installed - set(pinned))}"
    assert pinned["torch"] == "2.13.0"


NOTHING_BUT_NUMPY = """
import json, sys
ALLOWED = {"numpy", "spotbench"}
class Block:
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        if top not in sys.stdlib_module_names and top not in ALLOWED and not top.startswith("_"):
            raise ImportError(f"{name} is not installed on the robot")
sys.meta_path.insert(0, Block())
for blocked in ("torch", "pybullet", "gymnasium", "stable_baselines3", "sb3_contrib", "matplotlib", "scipy", "smbus2"):
    try:
        __import__(blocked)
        sys.exit(f"the blocker let {blocked} through")
    except ImportError:
        pass
from spotbench.deploy import Controller, Pca9685
c = Controller.load(sys.argv[1])
q = c.reset()
obs = c.observation(**{k: v for k, v in c.readings([0.0] * c.observation_dim).items()})
for _ in range(3):
    q = c.step(obs)
us = c.pulse_widths(q)
class Bus:
    def __init__(self): self.writes = []
    def write_byte_data(self, *a): self.writes.append(a)
    def write_i2c_block_data(self, *a): self.writes.append(a)
bus = Bus()
Pca9685(bus).write(us, c.calibration.channels)
# the robot runtime's modules: driver, filter, loop, log and replay, foot switches (gpiod stays unimported)
from spotbench.deploy import attitude, clock, feet, i2c, imu, mounting, mpu6050, poses, runtime, schedule, steplog
tilt = attitude.TiltFilter(c.control_dt)
tilt.reset([0.0, 0.0, 9.81])
assert abs(tilt.update([0.5, 0.0, 0.0], [0.0, 0.0, 9.81])[0] - 0.5 * 0.99 * c.control_dt) < 1e-3
ticks = schedule.Schedule(clock.MonotonicClock(), 0.001)
ticks.finish(ticks.wait())
assert mounting.parse_mount("x,-y,-z")[2, 2] == -1 and mpu6050.decode_burst([0xFF] * 14).tolist() == [-1] * 7
assert poses.rest_pose().shape == (12,) and runtime.termination_tilt(c, 0.5) == 0.5
try:
    i2c.open_bus(1)
    sys.exit("open_bus found smbus2 behind the blocker")
except ModuleNotFoundError as exc:
    assert exc.name == "smbus2", exc.name
heavy = sorted({m.split(".")[0] for m in sys.modules} - set(sys.stdlib_module_names) - ALLOWED)
print(json.dumps({"q": list(map(float, q)), "us": list(map(float, us)), "writes": len(bus.writes), "heavy": heavy}))
"""


def test_the_robot_side_runs_with_nothing_but_numpy_importable(tiny_runs, tmp_path):
    _, export = tiny_runs["ars"]
    script = tmp_path / "robot.py"
    script.write_text(NOTHING_BUT_NUMPY)
    done = subprocess.run([sys.executable, str(script), str(export)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert len(result["q"]) == 12 and len(result["us"]) == 12 and result["writes"] > 0
    assert not [m for m in result["heavy"] if not m.startswith("_")], result["heavy"]


WITHOUT = """
import sys
BLOCKED = set(sys.argv[1].split(","))
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, Block())
from spotbench.cli import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize(
    ("blocked", "argv", "extra"),
    [
        ("pybullet,gymnasium,matplotlib,scipy,imageio,tqdm", ["walk", "--episodes", "1"], "sim"),
        ("matplotlib,scipy", ["report", "{tmp}"], "sim"),
        (
            "torch,stable_baselines3,sb3_contrib",
            ["train", "--algo", "ppo", "--steps", "64", "--out", "{tmp}/r"],
            "train",
        ),
        ("pybullet,gymnasium,torch", ["train", "--algo", "sac", "--steps", "64", "--out", "{tmp}/r"], "train"),
        ("torch,stable_baselines3,sb3_contrib", ["walk", "--policy", "{run}"], "train"),
        ("ray", ["study", "--out", "{tmp}/s", "--executor", "ray", "--steps", "1k", "--no-progress"], "ray"),
    ],
)
def test_a_command_without_its_extra_names_the_extra_in_one_line(blocked, argv, extra, tiny_runs, tmp_path):
    script = tmp_path / "without.py"
    script.write_text(WITHOUT)
    argv = [a.format(tmp=tmp_path, run=tiny_runs["ars"][0]) for a in argv]
    done = subprocess.run(
        [sys.executable, str(script), blocked, *argv], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
    assert f"`spotbench {argv[0]}` needs the extra [{extra}]" in done.stderr
    assert f"pip install 'spotbench[{extra}]'" in done.stderr
    assert not (tmp_path / "s").exists() and not (tmp_path / "r").exists(), "a command that cannot run wrote"
    # the help never needs an extra
    assert subprocess.run([sys.executable, str(script), blocked, "--help"], capture_output=True).returncode == 0
