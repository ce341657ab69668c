"""The precision of SAC's matrix products, resolved against the machine it trains on.

bfloat16 pays only where the hardware multiplies it natively: on a CPU with AMX or AVX-512 BF16
(Intel Sapphire Rapids and later, AMD Zen 4 and later) a 256x256 bfloat16 product runs several
times faster than a float32 one; elsewhere PyTorch emulates it, slower than float32. So 'auto'
takes bfloat16 only where it is fast, says once when it is not, and the resolved name is what a
run's config.json and a study's spec record.
"""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path

import torch

PRECISIONS = ("auto", "float32", "bfloat16")
PRECISION_DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}
FAST_BF16_CPU_FLAGS = frozenset({"amx_bf16", "avx512_bf16"})


def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags (Linux /proc/cpuinfo; empty elsewhere)."""
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.is_file():
        return frozenset()
    for line in cpuinfo.read_text().splitlines():
        if line.startswith("flags"):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def fast_bfloat16(device: str) -> bool:
    """Whether `device` ('cpu' or 'cuda') multiplies bfloat16 matrices natively."""
    if device == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    return bool(cpu_flags() & FAST_BF16_CPU_FLAGS)


@cache
def _say_once(message: str) -> None:
    print(f"spotbench: {message}", file=sys.stderr)


def resolve_precision(name: str, device: str) -> str:
    """'float32' or 'bfloat16' for `name` in PRECISIONS on `device`: auto is bfloat16 where it is
    fast. Where it is not, auto says once that it uses float32, and an explicit bfloat16 (a study
    keeping its runs alike) says once that it will be slow; neither happens silently."""
    from spotbench.errors import UsageError

    if name not in PRECISIONS:
        raise UsageError(f"unknown precision {name!r}: choose one of {', '.join(PRECISIONS)}")
    fast = fast_bfloat16(device)
    if name == "auto":
        if not fast:
            _say_once(f"no fast bfloat16 on this {device} (needs AMX or AVX-512 BF16): SAC trains in float32")
        return "bfloat16" if fast else "float32"
    if name == "bfloat16" and not fast:
        _say_once(f"bfloat16 on this {device} is emulated (no AMX or AVX-512 BF16): SAC will train slowly")
    return name
