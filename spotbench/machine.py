"""Which CPU this is, in the terms that change what spotbench measures: its model, its vendor
(which decides MKL's kernels, and so a trained policy's last bits: docs/reproducibility.md), and
the features that decide its speed and its last bits (AVX-512, AMX, native bfloat16). Measured
rates (spotbench/study/rates.json) and every finished run's status.json record it, so that a dry
run on another CPU can say that the times it prints are another machine's, and a reader can see
which runs a machine can reproduce exactly. No torch and no PyBullet here: the dry run reads it.
"""

from __future__ import annotations

import os
import platform
from functools import cache
from pathlib import Path
from typing import Any

FAST_BF16_CPU_FLAGS = frozenset({"amx_bf16", "avx512_bf16"})
"""Either one multiplies bfloat16 natively (Intel Sapphire Rapids and later, AMD Zen 4 and later)."""
NOTABLE_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16")
"""The feature flags a record of the CPU keeps: what picks the kernels of numpy's OpenBLAS and of
PyTorch, and whether bfloat16 is native."""


@cache
def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags (Linux /proc/cpuinfo; empty elsewhere)."""
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.is_file():
        return frozenset()
    for line in cpuinfo.read_text().splitlines():
        if line.startswith("flags"):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


@cache
def cpu_model() -> str:
    """The CPU's model name (Linux), else the processor string Python has, else the architecture."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


@cache
def cpu_vendor() -> str | None:
    """The CPU's vendor: Linux's vendor_id ('GenuineIntel', 'AuthenticAMD'), else the processor
    string Python has, else None."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("vendor_id"):
                return line.split(":", 1)[1].strip() or None
    return platform.processor() or None


def cpu_record() -> dict[str, Any]:
    """This CPU as rates.json and status.json record it: {"model": ..., "vendor": cpu_vendor(),
    "flags": [the NOTABLE_FLAGS it has]}. Records made before spotbench recorded the vendor have
    no "vendor"."""
    return {"model": cpu_model(), "vendor": cpu_vendor(), "flags": [f for f in NOTABLE_FLAGS if f in cpu_flags()]}


def describe(record: dict[str, Any]) -> str:
    """'Intel(R) Xeon(R) Processor (GenuineIntel, AVX-512, native bfloat16)' for a cpu_record();
    without the vendor where the record has none ('Intel(R) Xeon(R) Processor (AVX-512, native
    bfloat16)')."""
    flags = set(record.get("flags", ()))
    simd = "AVX-512" if "avx512f" in flags else "AVX2" if "avx2" in flags else "no AVX2"
    bf16 = "native bfloat16" if flags & FAST_BF16_CPU_FLAGS else "no native bfloat16"
    vendor = record.get("vendor")
    return f"{record.get('model', 'an unrecorded CPU')} ({f'{vendor}, ' if vendor else ''}{simd}, {bf16})"


def machine_line() -> str:
    """'2-core x86_64 (Intel(R) Xeon(R) Processor)': the machine a measurement ran on."""
    return f"{os.cpu_count()}-core {platform.machine()} ({cpu_model()})"


def avx2_kernel_environment() -> dict[str, str]:
    """Environment variables under which a new process takes the kernels an AVX2-only CPU (an AMD
    EPYC up to Zen 3) takes: OpenBLAS's Haswell kernels and numpy's dispatch without its AVX-512
    targets. How tests and benchmarks check the AVX2 path on an AVX-512 machine (issue #30)."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__

    above = [f for f in __cpu_dispatch__ if f != "X86_V3" and __cpu_features__.get(f)]
    return {"OPENBLAS_CORETYPE": "Haswell"} | ({"NPY_DISABLE_CPU_FEATURES": " ".join(above)} if above else {})
