"""Statistics of evaluation results, computed by SciPy: the Wilson score interval of a success
rate and the exact McNemar test of two runs compared episode by episode.

Both stay finite and exact for any number of episodes (SciPy sums the binomial distribution
without forming ``2**n``).  SciPy is imported when a statistic is first computed: it comes with the
``train`` and ``test`` extras."""

from __future__ import annotations

Z_95 = 1.959963984540054
"""The standard normal quantile of 0.975: the z of a two-sided 95 % interval."""


def wilson_interval(successes: int, n: int, z: float = Z_95) -> list[float]:
    """Wilson score interval [low, high] for a binomial proportion: ``successes`` out of ``n``
    trials, at the two-sided confidence level of the standard normal quantile ``z`` (the default,
    1.96, is the 95 % interval).  [0.0, 1.0] when there are no trials (``n <= 0``)."""
    if n <= 0:
        return [0.0, 1.0]
    from scipy import special, stats

    confidence = 0.95 if z == Z_95 else float(1.0 - 2.0 * special.ndtr(-z))
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return [max(0.0, float(ci.low)), min(1.0, float(ci.high))]


def mcnemar_exact_p(only_policy: int, only_reference: int) -> float:
    """Exact two-sided McNemar p-value of a paired comparison: ``only_policy`` trials the policy
    got right and the reference did not, ``only_reference`` the other way round.  The binomial
    test of the smaller count among the ``n`` discordant trials at probability 1/2: the chance of
    a split at least as uneven if neither were better.  1.0 when there is no discordant trial."""
    n = int(only_policy) + int(only_reference)
    if n == 0:
        return 1.0
    k = min(int(only_policy), int(only_reference))
    from scipy import stats

    return float(min(1.0, stats.binomtest(k, n, 0.5, alternative="two-sided").pvalue))
