"""A light, conventional command line: --version, help with every default and choice that imports
neither torch nor PyBullet, and a one-line error (exit status 2) for each class of bad input:
bad values, and missing, empty, corrupt and foreign files."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from spotbench import __version__
from spotbench.cli import build_parser, main

HEAVY = ("torch", "stable_baselines3", "sb3_contrib", "pybullet")
COMMANDS = ("walk", "bench", "train", "evaluate", "study", "report")


def _one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("spotbench: error:"), err
    return err[0]


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out.strip() == f"spotbench {__version__}"


def test_help_loads_neither_torch_nor_pybullet():
    code = (
        "import sys\nfrom spotbench.cli import main\n"
        f"for argv in [['--help']] + [[c, '--help'] for c in {COMMANDS!r}]:\n"
        "    try:\n        main(argv)\n    except SystemExit:\n        pass\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr
    assert out.stderr == ""  # no PyBullet banner
    for command in COMMANDS:
        assert f"\n    {command} " in out.stdout


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize("command", COMMANDS)
def test_every_argument_has_help_and_every_default_is_shown(command):
    sub = _subparsers(build_parser())[command]
    text = sub.format_help()
    for action in sub._actions:
        assert action.help, f"{command} {action.dest} has no help"
        if action.default not in (None, False, [], argparse.SUPPRESS) and action.option_strings:
            shown = " ".join(map(str, action.default)) if isinstance(action.default, list) else str(action.default)
            assert f"(default: {shown})" in " ".join(text.split()), f"{command} {action.dest}"


def test_options_with_a_fixed_set_of_values_list_their_choices():
    subs = _subparsers(build_parser())
    for command, option in (
        ("train", "--algo"),
        ("study", "--preset"),
        ("study", "--algos"),
        ("walk", "--terrain"),
        ("evaluate", "--sensing"),
    ):
        action = next(a for a in subs[command]._actions if option in a.option_strings)
        assert action.choices, (command, option)
        assert "{" + ",".join(action.choices) + "}" in subs[command].format_help()


def test_evaluate_has_no_flag_that_does_nothing():
    options = {o for a in _subparsers(build_parser())["evaluate"]._actions for o in a.option_strings}
    assert "--randomize" not in options and "--nominal" in options


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["walk", "--seconds", "abc"], "--seconds: 'abc' is not a positive number"),
        (["walk", "--seconds", "-2"], "--seconds: '-2' is not a positive number"),
        (["walk", "--seconds", "inf"], "--seconds: 'inf' is not a positive number"),
        (["walk", "--episodes", "1.5"], "--episodes: '1.5' is not a positive whole number"),
        (["walk", "--seed", "-1"], "--seed: '-1' is not a seed"),
        (["bench", "--terrains", "lava"], "--terrains: invalid choice: 'lava'"),
        (["train", "--algo", "dqn", "--out", "x"], "--algo: invalid choice: 'dqn'"),
        (["train", "--algo", "ppo", "--out", "x", "--threads", "0"], "--threads: '0' is not a positive whole number"),
        (["train", "--algo", "ppo", "--out", "x", "--steps", "many"], "--steps: 'many' is not a positive whole number"),
        (["evaluate", "x", "--episodes", "0"], "--episodes: '0' is not a positive whole number"),
        (["study", "--out", "x", "--workers", "two"], "--workers: 'two' is not a positive whole number"),
        (["report"], "the following arguments are required: study_dir"),
    ],
)
def test_bad_values_say_what_was_expected(capsys, tmp_path, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)
    assert needle in _one_line_error(capsys, argv)
    assert not any(tmp_path.iterdir())


CONFIG = {"algo": "ars", "scenario": "flat-contact", "seed": 0, "env": {"horizon": 20}}


def _run_dir(tmp_path: Path, config: str | None = json.dumps(CONFIG), model: bytes | None = None) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    if config is not None:
        (run / "config.json").write_text(config)
    if model is not None:
        (run / "model.zip").write_bytes(model)
    return run


@pytest.mark.parametrize(
    "make,needle",
    [
        (lambda tmp: tmp / "nowhere", "is not a run directory"),
        (lambda tmp: _run_dir(tmp, config=None), "missing file"),
        (lambda tmp: _run_dir(tmp, config=""), "empty file"),
        (lambda tmp: _run_dir(tmp, config='{"algo": "ars", '), "corrupt file"),
        (lambda tmp: _run_dir(tmp, config="[1, 2, 3]"), "expected an object"),
        (
            lambda tmp: _run_dir(tmp, config=json.dumps({k: v for k, v in CONFIG.items() if k != "scenario"})),
            "has no 'scenario'",
        ),
        (lambda tmp: _run_dir(tmp, config=json.dumps({**CONFIG, "scenario": "moon-contact"})), "no valid 'scenario'"),
        (lambda tmp: _run_dir(tmp, config=json.dumps({**CONFIG, "env": []})), "no valid 'scenario' and 'env.horizon'"),
        (lambda tmp: _run_dir(tmp), "is not a finished run directory"),
        (lambda tmp: _run_dir(tmp, model=b"not a zip"), "cannot load the model"),
    ],
)
def test_evaluate_on_bad_run_directories(capsys, tmp_path, make, needle):
    run = make(tmp_path)
    assert needle in _one_line_error(capsys, ["evaluate", str(run), "--episodes", "1"])
    assert not (run / "eval").exists()


def test_evaluate_with_a_corrupt_observation_filter(capsys, tmp_path):
    from sb3_contrib import ARS

    from spotbench.envs.config import scenario
    from spotbench.envs.spot_env import SpotMicroEnv

    run = _run_dir(tmp_path)
    env = SpotMicroEnv(config=scenario("flat", horizon=20))
    ARS("LinearPolicy", env, n_delta=2, seed=0).save(run / "model.zip")
    env.close()
    (run / "vecnormalize.pkl").write_bytes(b"\x80\x04garbage")
    assert "cannot load the observation filter" in _one_line_error(capsys, ["evaluate", str(run)])


def test_train_and_study_refuse_a_file_as_their_directory(capsys, tmp_path):
    target = tmp_path / "notes.txt"
    target.write_text("mine")
    assert "is a file, not a run directory" in _one_line_error(
        capsys, ["train", "--algo", "ppo", "--steps", "64", "--out", str(target)]
    )
    assert "is a file, not a study directory" in _one_line_error(
        capsys, ["study", "--out", str(target), "--no-progress"]
    )
    assert target.read_text() == "mine"


def test_a_corrupt_timing_file_stops_a_study_before_any_work(capsys, tmp_path):
    study = tmp_path / "study"
    study.mkdir()
    (study / "timing.json").write_text('{"sessions": [')
    assert "corrupt file" in _one_line_error(capsys, ["study", "--out", str(study), "--no-progress"])
    assert [p.name for p in study.iterdir()] == ["timing.json"]
