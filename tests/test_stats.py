"""agents.evaluation.stats: the Wilson interval and the exact McNemar p-value, checked against exact
rational arithmetic (math.comb and fractions.Fraction), for small and for large runs."""

from __future__ import annotations

import math
from fractions import Fraction

import pytest

pytest.importorskip("scipy")

from agents.evaluation.stats import mcnemar_exact_p, wilson_interval


def _wilson_closed_form(k: int, n: int, z: float) -> list[float]:
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return [max(0.0, centre - half), min(1.0, centre + half)]


def _mcnemar_exact(only_policy: int, only_reference: int) -> float:
    """2 P(X <= min) for X ~ Binomial(n, 1/2), capped at 1, in exact rationals."""
    n, k = only_policy + only_reference, min(only_policy, only_reference)
    if n == 0:
        return 1.0
    return float(min(Fraction(1), Fraction(2 * sum(math.comb(n, i) for i in range(k + 1)), 2**n)))


def test_wilson_interval_known_values():
    # the closed form in 40-digit decimal arithmetic; for 0 of n the upper end is z^2 / (n + z^2)
    assert wilson_interval(27, 30) == pytest.approx([0.74378917420815919, 0.96540011125266581], abs=1e-12)
    assert wilson_interval(5, 10) == pytest.approx([0.23659309051256400, 0.76340690948743600], abs=1e-12)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.27753279986288920, abs=1e-12)
    assert wilson_interval(10, 10)[1] == 1.0


@pytest.mark.parametrize("n", [1, 2, 7, 30, 200, 5000])
@pytest.mark.parametrize("z", [1.959963984540054, 1.0, 2.5758293035489004])
def test_wilson_interval_is_the_closed_form(n, z):
    for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
        assert wilson_interval(k, n, z) == pytest.approx(_wilson_closed_form(k, n, z), abs=1e-12), (k, n, z)


def test_wilson_interval_without_trials_is_everything():
    assert wilson_interval(0, 0) == [0.0, 1.0]
    assert wilson_interval(3, -1) == [0.0, 1.0]


def test_mcnemar_p_equals_the_exact_sum_for_small_runs():
    for only_policy in range(25):
        for only_reference in range(25):
            expected = _mcnemar_exact(only_policy, only_reference)
            assert mcnemar_exact_p(only_policy, only_reference) == pytest.approx(expected, rel=1e-12, abs=0)
    assert mcnemar_exact_p(5, 0) == 0.0625  # 2 / 2^5
    assert mcnemar_exact_p(0, 0) == 1.0
    assert mcnemar_exact_p(1, 1) == 1.0


@pytest.mark.parametrize("only_policy, only_reference", [(512, 512), (600, 424), (424, 600), (2500, 2500),
                                                         pytest.param(2600, 2400, marks=pytest.mark.slow),
                                                         pytest.param(2400, 2600, marks=pytest.mark.slow),
                                                         (5000, 0), (1024, 0)])
def test_mcnemar_p_is_finite_and_exact_for_thousands_of_discordant_episodes(only_policy, only_reference):
    expected = _mcnemar_exact(only_policy, only_reference)
    p = mcnemar_exact_p(only_policy, only_reference)
    assert math.isfinite(p) and 0.0 <= p <= 1.0
    assert p == pytest.approx(expected, rel=1e-9, abs=1e-300)


def test_mcnemar_p_of_large_splits():
    assert mcnemar_exact_p(512, 512) == 1.0
    assert mcnemar_exact_p(2500, 2500) == 1.0
    p = mcnemar_exact_p(600, 424)
    assert 0.0 < p < 1e-7 and p == pytest.approx(_mcnemar_exact(600, 424), rel=1e-9)
    assert mcnemar_exact_p(5000, 0) == 0.0  # 2 / 2^5000 is below the smallest float
    assert mcnemar_exact_p(1024, 0) == pytest.approx(2.0 ** -1023, rel=1e-9)


def test_paired_comparison_p_value_for_a_thousand_discordant_episodes():
    from agents.evaluation import paired_comparison

    policy = [{"seed": i, "damage_free_success": i < 600} for i in range(1024)]
    reference = [{"seed": i, "damage_free_success": i >= 600} for i in range(1024)]
    c = paired_comparison(policy, reference)
    assert (c["only_policy"], c["only_reference"]) == (600, 424)
    assert c["p_value"] == pytest.approx(_mcnemar_exact(600, 424), rel=1e-9)
