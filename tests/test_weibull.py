"""Weibull statistics of crushing strength: estimators, fits, size effect, Eq. 23, class table."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from crushgen.analysis.weibull import (
    DroppedValues,
    class_table,
    eq23_fit,
    strong_share,
    linear_fit,
    mle_fit,
    size_effect,
    survival_probability,
    weibull_mle,
)

M_TRUE, S0_TRUE = 3.0, 30.0  # MPa


def weibull_sample(n: int, seed: int, m: float = M_TRUE, s0: float = S0_TRUE) -> np.ndarray:
    return stats.weibull_min.rvs(m, scale=s0, size=n, random_state=np.random.default_rng(seed))


# ------------------------------------------------------------ survival probability


def test_survival_probability_rank_is_the_studys_i_over_n():
    sigma, ps = survival_probability([3.0, 1.0, 4.0, 2.0])
    np.testing.assert_array_equal(sigma, [1.0, 2.0, 3.0, 4.0])
    # i = grains with strength >= σ: 4, 3, 2, 1 of N = 4
    np.testing.assert_allclose(ps, [1.0, 0.75, 0.5, 0.25])


@pytest.mark.parametrize(
    "estimator, expected",
    [("median", [0.875, 0.625, 0.375, 0.125]), ("mean", [0.8, 0.6, 0.4, 0.2])],
)
def test_survival_probability_plotting_positions(estimator, expected):
    _, ps = survival_probability([3.0, 1.0, 4.0, 2.0], estimator)
    np.testing.assert_allclose(ps, expected)


def test_tied_strengths_share_a_survival_probability():
    sigma, ps = survival_probability([2.0, 1.0, 2.0, 5.0, 3.0])
    np.testing.assert_array_equal(sigma, [1.0, 2.0, 2.0, 3.0, 5.0])
    # both grains at 2.0 survive 2.0: i = 4 for each
    np.testing.assert_allclose(ps, [1.0, 0.8, 0.8, 0.4, 0.2])


def test_unknown_estimator_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown estimator 'hazen'.*rank, median, mean"):
        survival_probability([1.0, 2.0, 3.0], "hazen")


# -------------------------------------------------------------------- linear fit


def quantile_points(ps: np.ndarray, m: float, s0: float) -> np.ndarray:
    """Strengths lying exactly on the Weibull line at survival probabilities ``ps``."""
    return s0 * np.log(1.0 / ps) ** (1.0 / m)


@pytest.mark.parametrize("estimator", ["median", "mean"])
def test_linear_fit_is_exact_on_quantile_points(estimator):
    n = 20
    i = np.arange(n, 0, -1)
    ps = (i - 0.5) / n if estimator == "median" else i / (n + 1)
    fit = linear_fit(quantile_points(ps, 2.7, 41.0), estimator)
    assert fit.m == pytest.approx(2.7, rel=1e-12)
    assert fit.sigma0 == pytest.approx(41.0, rel=1e-12)
    assert fit.r2 == pytest.approx(1.0, abs=1e-12)
    assert fit.n == fit.n_fit == n


def test_linear_fit_rank_drops_only_the_ps_one_point():
    n = 10
    ps = np.arange(n, 0, -1) / n
    x = quantile_points(ps[1:], 3.1, 25.0)
    # the weakest grain (Ps = 1) sits at an arbitrary lower strength: it must not matter
    fit = linear_fit(np.r_[0.3 * x.min(), x], "rank")
    assert fit.m == pytest.approx(3.1, rel=1e-12)
    assert fit.sigma0 == pytest.approx(25.0, rel=1e-12)
    assert (fit.n, fit.n_fit, fit.method) == (n, n - 1, "linear/rank")


def test_linear_fit_on_weibull_data_is_close():
    fit = linear_fit(weibull_sample(500, seed=1), "median")
    assert fit.m == pytest.approx(M_TRUE, rel=0.1)
    assert fit.sigma0 == pytest.approx(S0_TRUE, rel=0.03)
    assert fit.r2 > 0.97


def test_linear_fit_with_ties_does_not_crash():
    fit = linear_fit([10.0, 12.0, 12.0, 12.0, 15.0, 20.0, 20.0])
    assert np.isfinite(fit.m) and fit.m > 0
    assert fit.n_fit == 6


# ---------------------------------------------------------------------------- MLE


@pytest.mark.parametrize("seed, n", [(3, 35), (4, 500), (5, 8)])
def test_own_mle_matches_scipy(seed, n):
    x = weibull_sample(n, seed)
    m, s0 = weibull_mle(x)
    m_ref, _, s0_ref = stats.weibull_min.fit(x, floc=0)
    assert m == pytest.approx(m_ref, rel=1e-4)
    assert s0 == pytest.approx(s0_ref, rel=1e-4)


def test_own_mle_is_scale_free_and_handles_extreme_moduli():
    # strengths in Pa and a very large or very small modulus: no overflow
    for m_true in (0.4, 40.0):
        x = weibull_sample(200, seed=6, m=m_true, s0=3e7)
        m, s0 = weibull_mle(x)
        m_ref, _, s0_ref = stats.weibull_min.fit(x, floc=0)
        assert m == pytest.approx(m_ref, rel=1e-4)
        assert s0 == pytest.approx(s0_ref, rel=1e-4)
        assert weibull_mle(x / 1e6)[0] == pytest.approx(m, rel=1e-10)


@pytest.mark.parametrize("n", [35, 500])
def test_mle_fit_recovers_parameters_within_its_intervals(n):
    fit = mle_fit(weibull_sample(n, seed=11), n_boot=2000, seed=0)
    assert fit.m_ci[0] < M_TRUE < fit.m_ci[1]
    assert fit.sigma0_ci[0] < S0_TRUE < fit.sigma0_ci[1]
    assert fit.m_ci[0] < fit.m < fit.m_ci[1]
    assert fit.sigma0_ci[0] < fit.sigma0 < fit.sigma0_ci[1]
    assert (fit.method, fit.n, fit.ci) == ("mle", n, 0.95)


def test_mle_intervals_narrow_with_sample_size():
    small = mle_fit(weibull_sample(35, seed=11), n_boot=1000)
    large = mle_fit(weibull_sample(500, seed=11), n_boot=1000)
    assert np.diff(large.m_ci)[0] < 0.5 * np.diff(small.m_ci)[0]


def test_mle_bootstrap_is_reproducible_and_fast():
    x = weibull_sample(35, seed=12)
    start = time.perf_counter()
    a = mle_fit(x, n_boot=2000, seed=7)
    assert time.perf_counter() - start < 3.0
    assert a == mle_fit(x, n_boot=2000, seed=7)
    assert a.m_ci != mle_fit(x, n_boot=2000, seed=8).m_ci


def test_mle_bootstrap_coverage():
    # percentile intervals of m under-cover a little at N = 35 (about 0.90 in
    # 1000 repeats); σ0's are close to nominal
    repeats = 150
    hits = np.zeros(2)
    for r in range(repeats):
        fit = mle_fit(weibull_sample(35, seed=1000 + r), n_boot=400, seed=r)
        hits += [fit.m_ci[0] <= M_TRUE <= fit.m_ci[1], fit.sigma0_ci[0] <= S0_TRUE <= fit.sigma0_ci[1]]
    coverage = hits / repeats
    assert np.all((coverage > 0.85) & (coverage < 0.99)), coverage


def test_mle_fit_without_bootstrap():
    fit = mle_fit(weibull_sample(35, seed=2), n_boot=0)
    assert fit.m_ci is None and fit.sigma0_ci is None and fit.ci is None


def test_tiny_sample_bootstrap_reports_degenerate_resamples():
    with pytest.warns(DroppedValues, match=r"resamples had all strengths equal"):
        fit = mle_fit([10.0, 11.0, 13.0], n_boot=200)
    assert np.isfinite(fit.m_ci).all()


# --------------------------------------------------------------------- bad input


@pytest.mark.parametrize("fit", [linear_fit, mle_fit, survival_probability])
def test_too_few_strengths(fit):
    with pytest.raises(ValueError, match=r"at least 3 strengths, got 2"):
        fit([1.0, 2.0])


@pytest.mark.parametrize(
    "values, pattern",
    [
        ([1.0, np.nan, 2.0, 3.0], r"1 non-finite value\(s\) \[nan\] at index \[1\]"),
        ([1.0, np.inf, 2.0, 3.0], r"non-finite value\(s\) \[inf\]"),
        ([1.0, -2.0, 0.0, 3.0], r"must be positive; got 2 value\(s\) <= 0: \[-2.0, 0.0\] at index \[1, 2\]"),
    ],
)
def test_invalid_strengths_are_named(values, pattern):
    for fit in (linear_fit, mle_fit):
        with pytest.raises(ValueError, match=pattern):
            fit(values)


def test_all_equal_strengths_are_refused():
    with pytest.raises(ValueError, match=r"all 4 strengths are equal"):
        mle_fit([5.0] * 4)
    with pytest.raises(ValueError, match=r"all 4 strengths are equal"):
        linear_fit([5.0] * 4)


def test_rank_fit_needs_two_distinct_points_after_the_drop():
    # the three tied weakest share Ps = 1 and are all dropped
    with pytest.raises(ValueError, match=r"estimator='median'"):
        linear_fit([1.0, 1.0, 1.0, 2.0])
    assert np.isfinite(linear_fit([1.0, 1.0, 1.0, 2.0], "median").m)


# ------------------------------------------------------------------- size effect

D = np.array([7.5, 10.5, 13.5, 16.5, 19.5])


def test_size_effect_recovers_exact_power_law():
    res = size_effect(D, 120.0 * D**-0.6, m=[3.0, 3.0, 3.0, 3.0, 3.0])
    assert res.alpha == pytest.approx(0.6, rel=1e-10)
    assert res.A == pytest.approx(120.0, rel=1e-10)
    assert res.r2 == pytest.approx(1.0)
    assert res.alpha_ci == pytest.approx((0.6, 0.6), abs=1e-8)
    assert res.alpha_weibull == pytest.approx(1.0)
    assert res.m_mean == pytest.approx(3.0)
    assert res.alpha_ci_boot is None and res.alpha_weibull_ci is None


def test_size_effect_intervals_from_noisy_classes():
    rng = np.random.default_rng(3)
    s0 = 120.0 * D**-0.6 * np.exp(0.03 * rng.standard_normal(D.size))
    s0_ci = np.c_[s0 * 0.9, s0 / 0.9]
    m, m_ci = np.array([3.2, 3.0, 2.9, 2.8, 2.7]), np.c_[[2.4] * 5, [3.8] * 5]
    res = size_effect(D, s0, sigma0_ci=s0_ci, m=m, m_ci=m_ci, n_boot=4000, seed=1)
    assert res.alpha_ci[0] < 0.6 < res.alpha_ci[1]
    assert res.alpha_ci_boot[0] < res.alpha < res.alpha_ci_boot[1]
    assert res.alpha_ci_boot[0] < 0.6 < res.alpha_ci_boot[1]
    assert res.alpha_weibull == pytest.approx(3.0 / m.mean())
    assert res.alpha_weibull_ci[0] < res.alpha_weibull < res.alpha_weibull_ci[1]
    # each m drawn with ln-sd ~0.12: the mean of 5 gives 3/m̄ a ~±10 % interval
    assert 0.05 < np.diff(res.alpha_weibull_ci)[0] / res.alpha_weibull < 0.4


def test_size_effect_on_the_studys_table3():
    # Table 3, simulation: σ0 falls from 39.8 to 24.5 MPa over 6-21 mm
    res = size_effect(D, [39.82, 35.28, 29.90, 26.19, 24.46], m=[3.15, 3.04, 3.01, 2.91, 2.79])
    assert 0.4 < res.alpha < 0.65
    assert res.alpha_weibull == pytest.approx(3.0 / np.mean([3.15, 3.04, 3.01, 2.91, 2.79]))


def test_size_effect_with_two_classes_has_no_t_interval():
    res = size_effect([7.5, 19.5], [40.0, 25.0])
    assert res.alpha == pytest.approx(np.log(40 / 25) / np.log(19.5 / 7.5))
    assert np.isnan(res.alpha_ci).all()


def test_size_effect_bad_input():
    with pytest.raises(ValueError, match=r"at least 2 size classes.*got 1"):
        size_effect([7.5], [40.0])
    with pytest.raises(ValueError, match=r"d has 2 value\(s\), expected 3"):
        size_effect([7.5, 10.5], [40.0, 35.0, 30.0])
    with pytest.raises(ValueError, match=r"sigma0 must be finite and positive"):
        size_effect([7.5, 10.5, 13.5], [40.0, np.nan, 30.0])
    with pytest.raises(ValueError, match=r"sigma0_ci must hold one \(low, high\) pair per size class"):
        size_effect([7.5, 10.5, 13.5], [40.0, 35.0, 30.0], sigma0_ci=[(35.0, 45.0)])


# ------------------------------------------------------------------------ Eq. 23


def test_eq23_fit_recovers_k1_k3_from_noisy_data():
    rng = np.random.default_rng(9)
    psi = rng.uniform(0.5, 6.0, 60)
    k1, k3 = 4.0, 12.0e6
    sigma = k3 * (1 + (k1 - 1) / (1 + psi)) * (1 + 0.02 * rng.standard_normal(psi.size))
    fit = eq23_fit(sigma, strong_share(psi))
    assert fit.k1 == pytest.approx(k1, abs=3 * fit.k1_se)
    assert fit.k3 == pytest.approx(k3, abs=3 * fit.k3_se)
    assert fit.k1_se < 0.1 * k1
    assert fit.r2 > 0.95
    assert (fit.n, fit.n_dropped) == (60, 0)


def test_eq23_fit_keeps_grains_without_a_strong_break_and_drops_only_undefined_ones():
    """Ψ = ∞ (only weak bonds broke) is x = 0 and stays in the fit; NaN (no bond broke) is dropped."""
    psi = np.array([0.5, 1.0, np.inf, 2.0, np.nan, 4.0])
    sigma = 10.0 * (1 + 2.0 / (1 + psi))
    with pytest.warns(DroppedValues, match=r"dropped 1 of 6"):
        fit = eq23_fit(np.where(np.isnan(psi), 10.0, sigma), strong_share(psi))
    assert (fit.n, fit.n_dropped) == (5, 1)
    assert fit.k1 == pytest.approx(3.0) and fit.k3 == pytest.approx(10.0)


def test_eq23_k1_standard_error_covers_the_truth():
    """The delta-method se of k1 is honest: over 300 noisy data sets k1 falls within 1.96 se in ~95 %."""
    rng = np.random.default_rng(4)
    hits = 0
    for _ in range(300):
        x = rng.uniform(0.0, 0.6, 30)
        sigma = 12.0 * (1 + 3.0 * x) + rng.normal(0, 1.5, x.size)
        fit = eq23_fit(sigma, x)
        hits += abs(fit.k1 - 4.0) <= 1.96 * fit.k1_se
    assert 0.90 <= hits / 300 <= 0.99


def test_eq23_fit_bad_input():
    with pytest.raises(ValueError, match=r"at least 3 finite"):
        eq23_fit([1.0, 2.0], [0.5, 1.0])
    with pytest.raises(ValueError, match=r"differ in length"):
        eq23_fit([1.0, 2.0, 3.0], [0.5, 1.0])
    with pytest.raises(ValueError, match=r"share between 0 and 1"):
        eq23_fit([1.0, 2.0, 3.0], [0.5, -1.0, 0.2])
    with pytest.raises(ValueError, match=r"two different x"):
        eq23_fit([1.0, 2.0, 3.0], [0.5, 0.5, 0.5])


# ------------------------------------------------------------------- class table


def results_frame() -> pd.DataFrame:
    big = weibull_sample(35, seed=21, s0=30.0) * 1e6
    mid = weibull_sample(20, seed=22, s0=36.0) * 1e6
    return pd.DataFrame({
        "size_class": ["18-21"] * 2 + ["6-9"] * 20 + ["12-15"] * 35 + ["odd"] * 3,
        "sigma": np.r_[[25e6, 27e6], mid, big, [np.nan, 5e6, 6e6]],
    })


def test_class_table_orders_classes_and_reports_mpa():
    table = class_table(results_frame(), n_boot=300)
    assert list(table["size_class"]) == ["6-9", "12-15", "18-21", "odd"]
    row = table.set_index("size_class").loc["12-15"]
    assert row["n"] == 35 and row["note"] == ""
    assert 20 < row["sigma0_mle_mpa"] < 40 and 20 < row["sigma0_lin_mpa"] < 40
    assert row["sigma0_mle_lo_mpa"] < row["sigma0_mle_mpa"] < row["sigma0_mle_hi_mpa"]
    assert row["m_mle_lo"] < row["m_mle"] < row["m_mle_hi"]
    assert row["mean_mpa"] == pytest.approx(results_frame().query("size_class == '12-15'")["sigma"].mean() / 1e6)


def test_class_table_notes_small_classes_and_dropped_values():
    table = class_table(results_frame(), n_boot=300).set_index("size_class")
    small = table.loc["18-21"]
    assert small["n"] == 2
    assert small["mean_mpa"] == pytest.approx(26.0)
    assert np.isnan(small[["m_lin", "m_mle", "sigma0_mle_mpa"]].astype(float)).all()
    assert "only 2 valid strength(s)" in small["note"] and "at least 3" in small["note"]
    odd = table.loc["odd"]
    assert odd["n"] == 2 and odd["n_invalid"] == 1
    assert "1 non-finite or non-positive strength(s) left out" in odd["note"]


def test_class_table_is_reproducible_per_class():
    df = results_frame()
    full = class_table(df, n_boot=300).set_index("size_class")
    alone = class_table(df[df["size_class"] == "12-15"], n_boot=300).set_index("size_class")
    assert full.loc["12-15", "m_mle_lo"] == alone.loc["12-15", "m_mle_lo"]


def test_class_table_missing_column():
    with pytest.raises(KeyError, match=r"no column\(s\) \['strength_pa'\]"):
        class_table(results_frame(), strength="strength_pa")


def test_a_sweep_s_eq23_fit_keeps_grains_with_no_strong_bond_broken():
    """Grains with p_h = 0 at the peak (Ψ = ∞) are in the fit; grains with no break are not."""
    import pandas as pd

    from crushgen.analysis.sweep_stats import fit_eq23

    rng = np.random.default_rng(2)
    n = 40
    x = np.where(rng.random(n) < 0.3, 0.0, rng.uniform(0.1, 0.5, n))
    p = rng.uniform(0.1, 0.2, n)
    p[:3] = 0.0  # no bond broke before the peak: x undefined
    sigma = (20.0 * (1 + 2.0 * x) + rng.normal(0, 0.5, n)) * 1e6
    results = pd.DataFrame({"sigma": sigma, "p_peak": p, "p_h_peak": x * p,
                            "size_class": np.repeat(["6-9", "9-12", "12-15", "15-18"], n // 4)})
    summary = fit_eq23(results)
    assert summary.n_points == n - 3 == summary.fit.n
    assert (x[3:] == 0).sum() >= 5  # the p_h = 0 grains are part of the fit
    assert summary.fit.k1 == pytest.approx(3.0, abs=3 * summary.fit.k1_se)
    assert summary.means is not None and summary.means.n == 4


@pytest.mark.parametrize("n", [8, 20, 35])
def test_pivotal_intervals_cover_and_the_bias_correction_removes_the_bias(n):
    """At the laboratory's sample sizes the pivotal intervals of m and σ0 hold the truth in ~95 % of
    samples, and m̂ / E[m̂/m] is unbiased; the MLE m itself is biased upward (+23 % at n = 8)."""
    from crushgen.analysis.weibull import m_bias_factor, mle_rows, pivotal_intervals

    rng = np.random.default_rng(100 + n)  # other draws than the pivots' own
    m_true, s0_true = 2.9, 33.7
    x = s0_true * rng.weibull(m_true, size=(1500, n))
    m_hat, s0_hat = mle_rows(x)
    cover_m = cover_s = 0
    for mh, sh in zip(m_hat, s0_hat):
        (m_lo, m_hi), (s_lo, s_hi) = pivotal_intervals(mh, sh, n)
        cover_m += m_lo <= m_true <= m_hi
        cover_s += s_lo <= s0_true <= s_hi
    assert 0.93 <= cover_m / len(m_hat) <= 0.97
    assert 0.93 <= cover_s / len(m_hat) <= 0.97
    factor = m_bias_factor(n)
    assert np.mean(m_hat) / m_true == pytest.approx(factor, rel=0.03)
    assert np.mean(m_hat / factor) == pytest.approx(m_true, rel=0.03)
    if n == 8:
        assert factor == pytest.approx(1.23, abs=0.02)


def test_mle_fit_offers_pivotal_intervals():
    x = stats.weibull_min.rvs(3.0, scale=30.0, size=8, random_state=5)
    fit = mle_fit(x, interval="pivotal")
    assert fit.m_ci[0] < fit.m < fit.m_ci[1] and fit.sigma0_ci[0] < fit.sigma0 < fit.sigma0_ci[1]
    assert fit.m_unbiased == pytest.approx(fit.m / 1.226, rel=0.02)
    with pytest.raises(ValueError, match="valid: percentile, pivotal"):
        mle_fit(x, interval="bca")


def test_the_study_s_estimator_vectorised_over_rows_matches_the_weibull_plot_fit():
    from crushgen.analysis.weibull import rank_fit_rows

    rng = np.random.default_rng(0)
    x = 30e6 * rng.weibull(3.0, size=(4, 35))
    x[1, :5] = x[1, 5]  # tied weakest grains: all at Ps = 1, left out
    x[2, 10:13] = x[2, 0]  # ties elsewhere share their i
    m, s0 = rank_fit_rows(x)
    for row in range(4):
        fit = linear_fit(x[row], "rank")
        assert m[row] == pytest.approx(fit.m, rel=1e-12) and s0[row] == pytest.approx(fit.sigma0, rel=1e-12)
    flat = rank_fit_rows(np.full((1, 6), 2e7))
    assert np.isnan(flat[0]).all() and np.isnan(flat[1]).all()
