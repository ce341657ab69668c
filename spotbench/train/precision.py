"""The precision of SAC's matrix products, resolved against the machine it trains on.

bfloat16 pays only where the hardware multiplies it natively: on a CPU with AMX or AVX-512 BF16
(Intel Sapphire Rapids and later, AMD Zen 4 and later) a 256x256 bfloat16 product runs several
times faster than a float32 one. Elsewhere PyTorch emulates it about 40 times slower than float32
(0.4 against 15.7 GFLOP/s on an AMD EPYC Zen 3, issue #30), so there a bfloat16 product is computed
from its definition instead (emulated_bfloat16; spotbench.train.sac_update._bmm): bfloat16
operands multiplied and summed in float32, the result rounded to bfloat16, at float32's speed.
'auto' takes bfloat16 only where it is native and says once when it is not; an explicit bfloat16
(a study keeping its runs alike) trains the same numbers everywhere up to the order of the sums.
The resolved name is what a run's config.json and a study's spec record: how the products were
computed is the machine's business, like the CPU's other last bits.
"""

from __future__ import annotations

import os
import sys
from functools import cache

import torch

from spotbench.machine import FAST_BF16_CPU_FLAGS, cpu_flags

PRECISIONS = ("auto", "float32", "bfloat16")
PRECISION_DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}


BF16_PRODUCTS_VARIABLE = "SPOTBENCH_BFLOAT16_PRODUCTS"
"""Environment variable that overrides how bfloat16 products run on the CPU: "float32" (computed
from the definition, what a CPU without native bfloat16 does by default) or "torch" (PyTorch's
own kernels: native where the CPU has them, its slow emulation elsewhere). For benchmarks and
tests that compare the two on one machine; unset, the CPU decides."""
BF16_PRODUCTS = ("float32", "torch")


def fast_bfloat16(device: str) -> bool:
    """Whether `device` ('cpu' or 'cuda') multiplies bfloat16 matrices natively."""
    if device == "cuda":
        return bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
    return bool(cpu_flags() & FAST_BF16_CPU_FLAGS)


@cache
def emulated_bfloat16() -> bool:
    """Whether this process computes its CPU bfloat16 products in float32 (from bfloat16 operands,
    the result rounded to bfloat16): where the CPU has no native bfloat16, or where
    SPOTBENCH_BFLOAT16_PRODUCTS says "float32". Decided once per process."""
    choice = os.environ.get(BF16_PRODUCTS_VARIABLE, "")
    if choice and choice not in BF16_PRODUCTS:
        from spotbench.errors import UsageError

        raise UsageError(f"{BF16_PRODUCTS_VARIABLE}={choice!r}: choose one of {', '.join(BF16_PRODUCTS)}, or unset it")
    return choice == "float32" if choice else not fast_bfloat16("cpu")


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
        _say_once(
            f"this {device} has no native bfloat16 (no AMX or AVX-512 BF16): SAC's bfloat16 products are "
            "computed in float32 from bfloat16 operands (the same numbers up to the order of the sums)"
        )
    return name
