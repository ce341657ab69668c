"""Step budgets as RL users write them (300000, 300_000, 3e5, 300k, 4M) for `train --steps`,
`train --eval-every` and `study --steps`; anything that is not a positive whole number of steps is
the one-line error it always was."""

from __future__ import annotations

import pytest

from spotbench.cli import build_parser, main

GOOD = [
    ("300000", 300_000),
    ("300_000", 300_000),
    ("3e5", 300_000),
    ("3E5", 300_000),
    ("1.5e5", 150_000),
    ("300k", 300_000),
    ("300K", 300_000),
    ("2.5k", 2_500),
    ("4M", 4_000_000),
    ("4m", 4_000_000),
    ("1", 1),
]
BAD = ["1.5", "-1", "1e-3", "abc", "0", "0.5", "1_", "1__000", "k", "3e5.0", "1e400000000", ""]
COMMANDS = {
    "train --steps": (["train", "--algo", "ppo", "--out", "x", "--steps"], "steps"),
    "train --eval-every": (["train", "--algo", "ppo", "--out", "x", "--eval-every"], "eval_every"),
    "study --steps": (["study", "--out", "x", "--steps"], "steps"),
}


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(("text", "value"), GOOD)
def test_budgets_are_read_as_people_write_them(command, text, value):
    argv, dest = COMMANDS[command]
    assert getattr(build_parser().parse_args([*argv, text]), dest) == value


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("text", BAD)
def test_what_is_not_a_whole_number_of_steps_is_a_one_line_error(command, text, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv, _ = COMMANDS[command]
    assert main([*argv, text]) == 2
    err = capsys.readouterr().err
    option = command.split()[1]
    assert err.count("\n") == 1 and err.startswith("spotbench: error: ")
    assert f"{option}: {text!r} is not a positive whole number" in err, err
    assert not list(tmp_path.iterdir()), "a refused command wrote something"
