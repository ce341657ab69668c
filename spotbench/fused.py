"""Short dot products that every CPU computes to the same bits: a sequential chain of fused
multiply-adds, s <- fma(x_i, y_i, s) from s = 0.

Why not `x @ y`: numpy hands float64 dot products and matrix-vector products to OpenBLAS, which
picks its kernels by CPU at load time. For the env's short products (3x3 rotations, 12 joint
accelerations, 14 actions) the AVX-512 kernels (SkylakeX and later, the development box) sum in
order with fused multiply-adds, while the AVX2 kernels (Haswell, Zen: any AMD EPYC up to Zen 3)
round each product before adding it. The results differ in the last bit in about half of all
products, and the env's trajectories with them (issue #30: the env fingerprint of an AMD machine,
939ef78e32c37f4b, is what this box gives under OPENBLAS_CORETYPE=Haswell; benchmarks/cpu_agreement.py
shows both kernels beside this module on one machine). An IEEE fused multiply-add is defined to
the bit (the exact a*b + c, rounded once), so this chain gives every CPU, with or without FMA
hardware, exactly what the AVX-512 kernels gave the committed studies.

The fma itself: Python's math.fma (3.13 and later), else the C library's fma through ctypes (glibc,
macOS, the Windows UCRT; each correctly rounded, in hardware or software), checked once on a case
that an unfused multiply-add gets wrong, else exact rational arithmetic. Each call costs about
0.5 us through ctypes, the env's 56 per control step under 30 us of a step of about 1 ms:
benchmarks/cpu_agreement.py measured the env at 1001 env steps/s with these and with numpy's @.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import math
from collections.abc import Callable

import numpy as np

Fma = Callable[[float, float, float], float]

_PROBE = (1.0 + 2.0**-30, 1.0 - 2.0**-30, -1.0)
"""a*b = 1 - 2^-60 exactly: fused, a*b - 1 is -2^-60; rounded first, a*b is 1.0 and the sum 0.0."""
_PROBE_RESULT = -(2.0**-60)


def fma_exact(a: float, b: float, c: float) -> float:
    """a*b + c rounded once, in exact integer arithmetic (every float is an integer over a power of
    two, and Python's int division rounds correctly): the reference the fast paths are checked on."""
    an, ad = a.as_integer_ratio()
    bn, bd = b.as_integer_ratio()
    cn, cd = c.as_integer_ratio()
    d = ad * bd
    if cd >= d:
        return (an * bn * (cd // d) + cn) / cd
    return (an * bn + cn * (d // cd)) / d


def _c_library_fma() -> Fma | None:
    """The C library's fma, when one loads and really fuses."""
    for name in (ctypes.util.find_library("m"), ctypes.util.find_library("c"), "ucrtbase"):
        if name is None:
            continue
        try:
            function = ctypes.CDLL(name).fma
        except (OSError, AttributeError):
            continue
        function.restype = ctypes.c_double
        function.argtypes = (ctypes.c_double, ctypes.c_double, ctypes.c_double)
        if function(*_PROBE) == _PROBE_RESULT:
            return function  # type: ignore[no-any-return]
    return None


def _choose_fma() -> Fma:
    native = getattr(math, "fma", None)
    if native is not None and native(*_PROBE) == _PROBE_RESULT:
        return native  # type: ignore[no-any-return]
    return _c_library_fma() or fma_exact


fma: Fma = _choose_fma()
"""a*b + c rounded once (the fastest correct implementation this Python offers)."""


def sum_of_squares(x: np.ndarray) -> float:
    """x @ x as a sequential fused chain from 0: s <- fma(x_i, x_i, s)."""
    s = 0.0
    for a in np.asarray(x, dtype=np.float64).tolist():
        s = fma(a, a, s)
    return s


def transpose_times(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """matrix.T @ vector (a body-frame reading of a world-frame vector), each entry a sequential
    fused chain down one column of `matrix`."""
    m = np.asarray(matrix, dtype=np.float64)
    v = np.asarray(vector, dtype=np.float64).tolist()
    out = np.empty(m.shape[1])
    for i, column in enumerate(m.T.tolist()):
        s = 0.0
        for a, b in zip(column, v, strict=True):
            s = fma(a, b, s)
        out[i] = s
    return out
