"""A binomial proportion and its Wilson score interval.

For k successes in n trials the Wilson interval at normal quantile z is

    (p̂ + z²/2n ± z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n),   p̂ = k/n.

Unlike p̂ ± z√(p̂(1−p̂)/n) it stays inside [0, 1] and does not collapse to a point at k = 0 or k = n,
which is where a landing campaign usually lives; its coverage is close to nominal already for tens
of trials.
"""

from __future__ import annotations

import math

Z95 = 1.959963984540054   # two-sided 95 % normal quantile


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)
