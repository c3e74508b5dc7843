"""How high a rate can be, given k events in n independent runs: the exact (Clopper–Pearson)
one-sided upper confidence bound. With k = 0 it is 1 − (1 − c)^(1/n), about 3/n at 95 % (the
rule of three): 0 collisions in 500 runs bound the collision rate below 0.6 %, not at 0."""

from __future__ import annotations

import math


def _at_most(k: int, n: int, p: float) -> float:
    """P(X <= k) for X ~ Binomial(n, p)."""
    if p <= 0.0:
        return 1.0
    if p >= 1.0:
        return 0.0 if k < n else 1.0
    lp, lq = math.log(p), math.log1p(-p)
    return min(1.0, sum(math.exp(math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1)
                                 + i * lp + (n - i) * lq) for i in range(k + 1)))


def upper_bound(k: int, n: int, confidence: float = 0.95) -> float:
    """The p at which seeing k or fewer events in n runs has probability 1 − confidence: rates
    above it would rarely give so few."""
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, not k={k}, n={n}")
    if k == n:
        return 1.0
    alpha = 1.0 - confidence
    if k == 0:
        return 1.0 - alpha ** (1.0 / n)
    lo, hi = k / n, 1.0
    for _ in range(100):  # P(X <= k) falls as p grows: bisect for alpha
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if _at_most(k, n, mid) > alpha else (lo, mid)
    return hi
