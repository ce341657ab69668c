"""spotbench.fused: the env's short products as a sequential chain of fused multiply-adds, the
same bits on every CPU, checked against exact rational arithmetic (which no CPU rounds)."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from spotbench.fused import fma, fma_exact, sum_of_squares, transpose_times


def _chain(xs: list[float], ys: list[float]) -> float:
    """The definition: s <- round(x*y + s) from 0, each step rounded once, in exact arithmetic."""
    s = 0.0
    for x, y in zip(xs, ys):
        s = float(Fraction(x) * Fraction(y) + Fraction(s))
    return s


def test_fma_rounds_once_where_a_multiply_then_add_rounds_twice():
    a, b = 1.0 + 2.0**-30, 1.0 - 2.0**-30  # a*b = 1 - 2^-60 exactly
    assert a * b - 1.0 == 0.0
    assert fma(a, b, -1.0) == fma_exact(a, b, -1.0) == -(2.0**-60)


def test_fma_and_its_exact_reference_agree_with_rational_arithmetic():
    rng = np.random.default_rng(0)
    values = rng.standard_normal((2000, 3)) * 2.0 ** rng.integers(-40, 40, (2000, 3))
    for a, b, c in values.tolist():
        exact = float(Fraction(a) * Fraction(b) + Fraction(c))
        assert fma(a, b, c) == exact and fma_exact(a, b, c) == exact


@pytest.mark.parametrize("n", [3, 12, 14])
def test_sum_of_squares_is_the_fused_chain(n):
    rng = np.random.default_rng(n)
    for x in rng.standard_normal((200, n)) * 50:
        assert sum_of_squares(x) == _chain(x.tolist(), x.tolist())
        assert sum_of_squares(x) == pytest.approx(float(x @ x), rel=1e-14)  # numpy's, on any CPU, to round-off


def test_transpose_times_is_the_fused_chain_down_each_column():
    rng = np.random.default_rng(1)
    for matrix, vector in zip(rng.standard_normal((200, 3, 3)), rng.standard_normal((200, 3)) * 9.81):
        out = transpose_times(matrix, vector)
        assert out.tolist() == [_chain(matrix[:, i].tolist(), vector.tolist()) for i in range(3)]
        np.testing.assert_allclose(out, matrix.T @ vector, rtol=1e-13, atol=1e-14)
