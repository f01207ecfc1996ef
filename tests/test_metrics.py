"""Run metrics checked against values worked out by hand or from textbook formulas."""
import math
import warnings

import numpy as np
import pytest

from softcli.analysis.metrics import (compliance_slope, noise_floor_rmse, penetration, rmse, rmse_mm,
                                      settling_time, variation_ratio, variation_ratio_pct, welch_pairs)


# ----------------------------------------------------------------------------- rmse
def test_rmse_is_the_rms_of_row_distances_and_skips_nan_rows():
    a = np.zeros((4, 3))
    b = np.array([[0.003, 0.004, 0.0], [0.0, 0.0, 0.0], [np.nan, 0, 0], [0.0, 0.0, 0.012]])
    # distances 5, 0, (skipped), 12 mm -> sqrt((25 + 0 + 144) / 3)
    assert rmse(a, b) == pytest.approx(math.sqrt(169 / 3) * 1e-3, rel=1e-12)
    assert rmse_mm(a, b) == pytest.approx(math.sqrt(169 / 3), rel=1e-12)
    a[1, 0] = np.nan
    assert rmse(a, b) == pytest.approx(math.sqrt(169 / 2) * 1e-3, rel=1e-12)
    assert math.isnan(rmse(np.full((2, 3), np.nan), np.zeros((2, 3))))
    with pytest.raises(ValueError):
        rmse(np.zeros((3, 3)), np.zeros((2, 3)))


def test_noise_floor_of_samples_on_a_sphere_is_its_radius():
    sigma = 2e-4
    offsets = sigma * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    samples = np.array([0.01, 0.02, 0.11]) + offsets
    assert noise_floor_rmse(samples) == pytest.approx(sigma, rel=1e-9)
    assert noise_floor_rmse(samples, ddof=1) == pytest.approx(sigma * math.sqrt(6 / 5), rel=1e-9)
    assert noise_floor_rmse(np.vstack([samples, [np.nan] * 3])) == pytest.approx(sigma, rel=1e-9)
    assert math.isnan(noise_floor_rmse(samples[:1], ddof=1))


def test_noise_floor_of_gaussian_samples_is_sigma_root_three():
    rng = np.random.default_rng(1)
    s = 0.11 + 1e-4 * rng.standard_normal((200000, 3))
    assert noise_floor_rmse(s) == pytest.approx(1e-4 * math.sqrt(3), rel=5e-3)


# ----------------------------------------------------------------------------- compliance
def test_compliance_slope_recovers_a_line_through_noise_orthogonal_to_it():
    loads = np.array([0.0, 10.0, 20.0, 30.0])
    e = 0.05  # mm; +e, -e, -e, +e has zero mean and zero correlation with the loads
    defl_mm = 0.2 + 0.15 * loads + e * np.array([1, -1, -1, 1])
    slope, intercept, r2 = compliance_slope(loads, defl_mm * 1e-3)
    assert slope == pytest.approx(0.15, rel=1e-12)
    assert intercept == pytest.approx(0.2, rel=1e-10)
    ss_tot = 0.15**2 * 500 + 4 * e**2  # sum (x - 15)^2 = 500
    assert r2 == pytest.approx(1 - 4 * e**2 / ss_tot, rel=1e-12)


def test_compliance_slope_skips_nan_and_gives_nan_without_two_loads():
    s, i, r2 = compliance_slope([0, 25, 50, 50], [0.0, 2.5e-3, 5e-3, np.nan])
    assert (s, i, r2) == pytest.approx((0.1, 0.0, 1.0))
    assert all(math.isnan(v) for v in compliance_slope([25, 25], [1e-3, 2e-3]))
    assert math.isnan(compliance_slope([0, 10], [1e-3, 1e-3])[2])


def test_variation_ratio_matches_the_seed_table_5():
    assert variation_ratio(0.13, 0.10) == pytest.approx(0.30)
    assert variation_ratio_pct(0.06, 0.10) == pytest.approx(-40.0)
    assert math.isnan(variation_ratio(0.1, 0.0)) and math.isnan(variation_ratio_pct(0.1, float("nan")))


# ----------------------------------------------------------------------------- Welch
def _t_sf_two_sided(t, nu):
    """2 * P(T > |t|) for Student's t with nu degrees of freedom, integrating the density."""
    c = math.exp(math.lgamma((nu + 1) / 2) - math.lgamma(nu / 2)) / math.sqrt(nu * math.pi)
    v, w = np.polynomial.legendre.leggauss(400)
    v, w = 0.5 * (v + 1), 0.5 * w  # on [0, 1]; u = |t| + v / (1 - v)
    u = abs(t) + v / (1 - v)
    return 2 * float(np.sum(w * c * (1 + u**2 / nu) ** (-(nu + 1) / 2) / (1 - v) ** 2))


def test_welch_pairs_match_the_textbook_formula():
    groups = {"k=0": [10.8, 11.5, 10.1, 11.0], "k=2.5": [8.2, 7.1, 9.0], "k=5": [5.9, 6.3, 5.2, 6.8, 5.5]}
    rows = welch_pairs(groups)
    assert [(r["a"], r["b"]) for r in rows] == [("k=0", "k=2.5"), ("k=0", "k=5"), ("k=2.5", "k=5")]
    for r in rows:
        xa, xb = np.array(groups[r["a"]]), np.array(groups[r["b"]])
        va, vb = xa.var(ddof=1) / len(xa), xb.var(ddof=1) / len(xb)
        t = (xa.mean() - xb.mean()) / math.sqrt(va + vb)
        nu = (va + vb) ** 2 / (va**2 / (len(xa) - 1) + vb**2 / (len(xb) - 1))
        assert r["t"] == pytest.approx(t, rel=1e-12)
        assert r["df"] == pytest.approx(nu, rel=1e-12)
        assert r["p"] == pytest.approx(_t_sf_two_sided(t, nu), rel=1e-6)
        assert (r["mean_a"], r["mean_b"]) == pytest.approx((xa.mean(), xb.mean()))
        assert (r["n_a"], r["n_b"]) == (len(xa), len(xb))


def test_welch_pairs_with_too_few_samples_give_nan_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rows = welch_pairs({0.0: [1.0], 1.25: [2.0, 2.5, np.nan], 2.5: [], 5.0: [3.0, 3.0]})
    by = {(r["a"], r["b"]): r for r in rows}
    assert len(rows) == 6
    assert math.isnan(by[(0.0, 1.25)]["p"]) and math.isnan(by[(0.0, 1.25)]["t"])
    assert by[(0.0, 1.25)]["mean_a"] == 1.0 and by[(1.25, 2.5)]["n_a"] == 2
    assert math.isnan(by[(1.25, 2.5)]["p"]) and math.isnan(by[(1.25, 2.5)]["mean_b"])
    assert not math.isnan(by[(1.25, 5.0)]["p"])


def test_welch_pairs_of_identical_noiseless_repeats():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rows = welch_pairs({"a": [2.0, 2.0, 2.0], "b": [1.0, 1.0, 1.0], "c": [1.0, 1.0, 1.0]})
    assert rows[0]["p"] == 0.0 and rows[0]["t"] == math.inf
    assert math.isnan(rows[2]["p"])


# ----------------------------------------------------------------------------- settling
def test_first_order_step_settles_to_5_percent_at_tau_ln_20():
    tau = 0.3
    t = np.linspace(0.0, 3.0, 3001) + 12.0  # the clock need not start at zero
    x = 0.02 * (1 - np.exp(-(t - 12.0) / tau))
    assert settling_time(t, x, final=0.02) == pytest.approx(tau * math.log(20), abs=1e-6)
    assert settling_time(t, x) == pytest.approx(tau * math.log(20), rel=1e-3)  # final from the last 10 %
    assert settling_time(t, x, final=0.02, band=0.02) == pytest.approx(tau * math.log(50), abs=1e-6)
    assert settling_time(t, x, final=0.02, band_abs=0.02 * math.exp(-2)) == pytest.approx(2 * tau, abs=1e-6)


def test_settling_of_a_3d_tip_trace_uses_the_distance():
    tau = 0.5
    t = np.linspace(0, 5, 5001)
    d = np.array([0.003, -0.004, 0.0])  # a 5 mm step
    x = np.array([0.0, 0.0, 0.11]) + (1 - np.exp(-t / tau))[:, None] * d
    assert settling_time(t, x, final=x[0] + d) == pytest.approx(tau * math.log(20), abs=1e-6)


def test_settling_edge_cases():
    t = np.arange(10.0)
    assert math.isnan(settling_time(t, [0, 1, 0, 1, 0, 1, 0, 1, 0, 1], final=0.5))  # never settles
    assert settling_time(t, np.full(10, 3.0), band_abs=0.1) == 0.0  # never left the band
    x = np.array([0, 1, 1, 1, 1, 1, 1, 1, 1, 1.0])
    # error 1 at t=0, 0 at t=1; band 0.05 is crossed 95 % of the way
    assert settling_time(t, x) == pytest.approx(0.95)
    x[5] = np.nan
    assert settling_time(t, x) == pytest.approx(0.95)


# ----------------------------------------------------------------------------- penetration
def test_penetration_depth_of_a_cross_section_near_the_obstacle():
    obs, r_obs, r_rob, z = (0.04, 0.005), 0.020, 0.0115, (0.09, 0.125)
    # a centreline point 28.5 mm from the axis along -x: the circles overlap by 31.5 - 28.5 = 3 mm
    p = np.array([[0.04 - 0.0285, 0.005, 0.11]])
    assert penetration(p, r_rob, obs, r_obs, z) == pytest.approx(0.003, rel=1e-12)
    # 20 mm off along a diagonal: 11.5 mm deep; the same point below the obstacle does not count
    q = np.array([[0.04 + 0.012, 0.005 + 0.016, 0.11], [0.04, 0.005, 0.13]])
    assert penetration(np.vstack([p, q]), r_rob, obs, r_obs, z) == pytest.approx(0.0115, rel=1e-12)
    assert penetration(q[1:], r_rob, obs, r_obs, z) == 0.0
    assert penetration(q[1:], r_rob, obs, r_obs, (0.13, 0.09)) == pytest.approx(0.0315)  # inclusive, any order


def test_penetration_of_the_seed_circle_into_the_seed_obstacle():
    # circle R = 25 mm about the origin, obstacle r = 20 mm at (40, 5) mm, robot contour 11.5 mm:
    # nearest point of the circle to the axis is sqrt(40^2 + 5^2) - 25 mm away
    ang = math.degrees(math.atan2(0.005, 0.04))
    th = np.radians(ang + np.linspace(-180, 180, 721))
    c = np.column_stack([0.025 * np.cos(th), 0.025 * np.sin(th), np.full(th.size, 0.11)])
    expected = 0.0115 + 0.020 - (math.hypot(0.04, 0.005) - 0.025)
    assert penetration(c, 0.0115, (0.04, 0.005), 0.020, (0.08, 0.115)) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(0.016189, abs=1e-6)


def test_no_penetration_when_clear():
    p = np.array([[0.0, 0.0, 0.11], [np.nan, 0, 0.11]])
    assert penetration(p, 0.0115, (0.04, 0.0), 0.020, (0.0, 0.2)) == 0.0  # 40 mm > 31.5 mm
    assert penetration(np.empty((0, 3)), 0.0115, (0.04, 0.0), 0.020, (0.0, 0.2)) == 0.0
