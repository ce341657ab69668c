"""What every subcommand's options share: value types whose errors a person understands, and the
help format that shows each option's default.

argparse words a type function's ValueError as "invalid <function name> value"; these raise
ArgumentTypeError instead, so the message says what was expected ("--seconds: 'abc' is not a
positive number").
"""

from __future__ import annotations

import argparse
import re
from decimal import Decimal


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends "(default: ...)" to every option that has a default worth showing (not None, an
    off flag or an empty list), a list as its words; choices are shown by argparse itself."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default in (None, False, []) or action.default is argparse.SUPPRESS or not action.option_strings:
            return action.help
        if isinstance(action.default, (list, tuple)):
            return f"{action.help} (default: {' '.join(map(str, action.default))})"
        return super()._get_help_string(action)


def _number(text: str, kind: type, description: str) -> float | int:
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {description}") from None


def positive_int(text: str) -> int:
    """A whole number of at least 1 (steps, episodes, workers, seeds)."""
    value = int(_number(text, int, "a positive whole number"))
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive whole number")
    return value


_STEPS = re.compile(r"(\d+(?:_\d+)*(?:\.\d+(?:_\d+)*)?(?:[eE][+-]?\d+)?)([kKmM]?)")
_MULTIPLIERS = {"": 1, "k": 1_000, "m": 1_000_000}
_MOST_STEPS = 10**15


def step_count(text: str) -> int:
    """A number of environment steps as RL users write budgets: 300000, 300_000, 3e5, 300k, 4M
    (k and M in either case); refused unless it is a whole number from 1 to 10^15 (1.5, 1e-3, -1)."""
    match = _STEPS.fullmatch(text.strip())
    if match is not None:
        try:
            value = Decimal(match.group(1).replace("_", "")) * _MULTIPLIERS[match.group(2).lower()]
            if 1 <= value <= _MOST_STEPS and value == value.to_integral_value():
                return int(value)
        except ArithmeticError:  # an exponent beyond Decimal's range
            pass
    raise argparse.ArgumentTypeError(f"{text!r} is not a positive whole number (e.g. 300000, 300_000, 3e5, 300k, 4M)")


def seed(text: str) -> int:
    """A random seed: a whole number of at least 0 (numpy refuses negative seeds)."""
    value = int(_number(text, int, "a seed (a whole number, 0 or more)"))
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a seed (a whole number, 0 or more)")
    return value


def positive_float(text: str) -> float:
    """A finite number above 0 (durations)."""
    value = float(_number(text, float, "a positive number"))
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number")
    return value


def chance(text: str) -> float:
    """A probability of at least 0 and below 1 (a chance per event: at 1 every one fails)."""
    value = float(_number(text, float, "a chance from 0 to below 1"))
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a chance from 0 to below 1")
    return value


_DURATION = re.compile(r"(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?", re.ASCII)


def duration_s(text: str) -> float:
    """A length of time in seconds, as people write one: 90m, 2h, 1h30m, 45s, or plain seconds (3600)."""
    text = text.strip()
    if text.isascii() and text.isdigit():
        return float(text)
    match = _DURATION.fullmatch(text)
    if text and match is not None:
        hours, minutes, seconds = (int(g or 0) for g in match.groups())
        return float(3600 * hours + 60 * minutes + seconds)
    raise argparse.ArgumentTypeError(f"{text!r} is not a duration (e.g. 90m, 2h, 1h30m, 45s)")
