"""The statistics of the results tables: Wilson intervals, Fisher's exact test, and the
paper's counts they are compared with (docs/EXPERIMENTS.md)."""

from __future__ import annotations

import math

Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile

PAPER_TABLE2 = {
    ("torus", "small"): 1.00,
    ("torus", "large"): 0.90,
    ("L", "small"): 1.00,
    ("L", "large"): 0.95,
}
# The paper's trial counts per band (docs/EXPERIMENTS.md, E1); its successes are rate × trials.
PAPER_TRIALS = {
    ("torus", "small"): 63,
    ("torus", "large"): 40,
    ("L", "small"): 70,
    ("L", "large"): 80,
}
PAPER_TABLE3 = {"linear": 0.33, "sinusoidal": 0.38}
# The project's own target for objects beyond the paper (no figure of the paper's to meet):
# success in the band n <= n_max and in the band n > n_max.
SHAPES_TARGET = {"small": 0.95, "large": 0.90}


def wilson(successes: int, trials: int) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate."""
    if trials == 0:
        return (0.0, 1.0)
    p, n, z2 = successes / trials, trials, Z95**2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half))


def fisher_exact(a: int, n_a: int, b: int, n_b: int) -> float:
    """Two-sided Fisher's exact p for successes a of n_a against b of n_b: the probability,
    given the margins, of a table at most as likely as the one seen."""
    k, n = a + b, n_a + n_b

    def prob(x: int) -> float:
        return math.comb(n_a, x) * math.comb(n_b, k - x) / math.comb(n, k)

    seen = prob(a)
    lo, hi = max(0, k - n_b), min(k, n_a)
    return min(1.0, sum(p for x in range(lo, hi + 1) if (p := prob(x)) <= seen * (1 + 1e-7)))


def paper_successes(obj: str, band: str) -> tuple[int, int] | None:
    """The paper's (successes, trials) in a band of Table II, or None for our own objects."""
    if (obj, band) not in PAPER_TRIALS:
        return None
    n = PAPER_TRIALS[(obj, band)]
    return round(PAPER_TABLE2[(obj, band)] * n), n
