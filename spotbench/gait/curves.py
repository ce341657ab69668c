"""Eq. 1 of the paper, the cubic Bezier, on its own: both the fixed stride (bezier.py) and the
steered gait (steer.py) build their swings from it."""

from __future__ import annotations


def cubic_bezier(p0: float, p1: float, p2: float, p3: float, s: float) -> float:
    """Eq. 1 for one coordinate: sum_k C(3,k) (1-s)^(3-k) s^k P_k."""
    t = 1.0 - s
    return t * t * t * p0 + 3.0 * t * t * s * p1 + 3.0 * t * s * s * p2 + s * s * s * p3
