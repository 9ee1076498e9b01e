"""A binomial proportion's Wilson score interval, from scipy.stats.

For k successes in n trials the Wilson interval at normal quantile z is

    (p̂ + z²/2n ± z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n),   p̂ = k/n.

Unlike p̂ ± z√(p̂(1−p̂)/n) it stays inside [0, 1] and does not collapse to a point at k = 0 or k = n,
which is where a landing campaign usually lives; its coverage is close to nominal already for tens
of trials.
"""

from __future__ import annotations

from scipy.stats import binomtest, norm

CONFIDENCE = 0.95
Z95 = float(norm.ppf(0.5 + CONFIDENCE / 2))   # the two-sided 95 % normal quantile the interval uses


def wilson(k: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """(low, high) of the Wilson interval for k successes in n trials; (0, 1) when there are none."""
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)
