"""Metrics of recorded runs (docs/protocols.md): tracking error, compliance, statistics, settling,
obstacle penetration, tracker noise.

Inputs are SI (m, s) unless the name says otherwise (`loads_g`); each function says the unit of
what it returns. Missing samples (NaN) are dropped rather than propagated, because a tracker
drop-out should cost one sample, not the whole metric; a metric with nothing left to compute
from is NaN, never an exception.
"""
from __future__ import annotations

import itertools
import math
import warnings

import numpy as np

__all__ = ["NAN", "rmse", "rmse_mm", "noise_floor_rmse", "compliance_slope", "variation_ratio",
           "variation_ratio_pct", "MIN_N", "CONFIDENCE", "holm", "welch_ci", "welch_pairs", "settling_time", "penetration"]

NAN = float("nan")


def _rows(a) -> np.ndarray:
    """A float array as (n, k) rows: a 1-D array is n rows of one coordinate."""
    a = np.asarray(a, dtype=float)
    return a[:, None] if a.ndim == 1 else a


def _finite_1d(values) -> np.ndarray:
    v = np.asarray(values, dtype=float).ravel()
    return v[np.isfinite(v)]


# ----------------------------------------------------------------------------- tracking error
def rmse(a, b) -> float:
    """Root-mean-square Euclidean distance between corresponding rows of a and b, (n, 3) each,
    in the inputs' unit. Rows with a NaN in either are skipped; NaN if none is left."""
    a, b = _rows(a), _rows(b)
    if a.shape != b.shape:
        raise ValueError(f"rmse: shapes differ, {a.shape} vs {b.shape}")
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    if not ok.any():
        return NAN
    d2 = np.sum((a[ok] - b[ok]) ** 2, axis=1)
    return float(np.sqrt(np.mean(d2)))


def rmse_mm(a_m, b_m) -> float:
    """rmse() of two (n, 3) arrays in metres, returned in millimetres."""
    return 1e3 * rmse(a_m, b_m)


def noise_floor_rmse(samples_m, ddof=0) -> float:
    """RMS distance of repeated samples (n, 3) of one static pose from their mean, in the samples'
    unit: the error a perfect robot would still show, to read an RMSE against.

    ddof=0 is the plain RMS about the sample mean (slightly low for few samples); ddof=1 is the
    unbiased estimate of the tracker's 3-D noise. NaN rows are skipped; NaN if n <= ddof.
    """
    s = _rows(samples_m)
    s = s[np.all(np.isfinite(s), axis=1)]
    if len(s) - ddof <= 0:
        return NAN
    d2 = np.sum((s - s.mean(axis=0)) ** 2, axis=1)
    return float(np.sqrt(d2.sum() / (len(s) - ddof)))


# ----------------------------------------------------------------------------- compliance
def compliance_slope(loads_g, deflections_m) -> tuple[float, float, float]:
    """Least-squares line of deflection [mm] against load [g] (seed tables 5-6).

    Returns (slope [mm/g], intercept [mm], r2). Pairs with a NaN are skipped; all NaN if fewer
    than two distinct loads remain; r2 is NaN when the deflections do not vary at all.
    """
    x = np.asarray(loads_g, dtype=float).ravel()
    y = 1e3 * np.asarray(deflections_m, dtype=float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"compliance_slope: {x.size} loads but {y.size} deflections")
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2 or np.ptp(x) == 0:
        return NAN, NAN, NAN
    xm, ym = x.mean(), y.mean()
    slope = float(np.sum((x - xm) * (y - ym)) / np.sum((x - xm) ** 2))
    intercept = float(ym - slope * xm)
    ss_res = float(np.sum((y - (intercept + slope * x)) ** 2))
    ss_tot = float(np.sum((y - ym) ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else NAN
    return slope, intercept, r2


def variation_ratio(value, baseline) -> float:
    """(value - baseline) / baseline, a fraction (positive: larger than the baseline, e.g.
    softer for a compliance). NaN if the baseline is zero or not finite."""
    value, baseline = float(value), float(baseline)
    if baseline == 0 or not math.isfinite(baseline):
        return NAN
    return (value - baseline) / baseline


def variation_ratio_pct(value, baseline) -> float:
    """variation_ratio() in percent, as the seed's tables 5 and 6 give it."""
    return 100.0 * variation_ratio(value, baseline)


# ----------------------------------------------------------------------------- statistics
def _welch(xa, xb) -> tuple[float, float, float]:
    """(t, two-sided p, Welch-Satterthwaite df) of Welch's t-test; NaN where undefined."""
    if len(xa) < 2 or len(xb) < 2:
        return NAN, NAN, NAN
    from scipy import stats

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")  # identical samples: scipy warns, then gives inf or NaN
        r = stats.ttest_ind(xa, xb, equal_var=False)
    df = getattr(r, "df", NAN)
    return float(r.statistic), float(r.pvalue), float(df)


MIN_N = 3  # repeats per group a reported test needs (see welch_pairs)
CONFIDENCE = 0.95


def holm(pvalues) -> list[float]:
    """Holm's step-down adjustment of a family of p-values (Holm 1979), controlling the family-wise error
    rate: sort the m p-values, multiply the i-th smallest (i = 1..m) by m - i + 1, carry the running
    maximum, cap at 1. NaN entries are not tests: they stay NaN and do not count in m. Same order as given."""
    p = np.asarray(list(pvalues), dtype=float)
    out = np.full(p.shape, NAN)
    ok = np.flatnonzero(np.isfinite(p))
    m = len(ok)
    if not m:
        return out.tolist()
    order = ok[np.argsort(p[ok], kind="stable")]
    running = 0.0
    for i, k in enumerate(order):
        running = max(running, min(1.0, (m - i) * p[k]))
        out[k] = running
    return out.tolist()


def welch_ci(xa, xb, level: float = CONFIDENCE) -> tuple[float, float, float]:
    """(difference mean_b - mean_a, lower, upper): the Welch confidence interval of the difference of two
    means (unequal variances, Welch-Satterthwaite df). NaN where undefined (a group under 2 values)."""
    xa, xb = _finite_1d(xa), _finite_1d(xb)
    if len(xa) < 2 or len(xb) < 2:
        return (float(xb.mean() - xa.mean()) if len(xa) and len(xb) else NAN), NAN, NAN
    from scipy import stats

    va, vb = xa.var(ddof=1) / len(xa), xb.var(ddof=1) / len(xb)
    diff = float(xb.mean() - xa.mean())
    se = math.sqrt(va + vb)
    if se == 0:
        return diff, diff, diff
    df = (va + vb) ** 2 / (va**2 / (len(xa) - 1) + vb**2 / (len(xb) - 1))
    half = float(stats.t.ppf(0.5 + level / 2, df)) * se
    return diff, diff - half, diff + half


def welch_pairs(groups, min_n: int = MIN_N, level: float = CONFIDENCE) -> list[dict]:
    """Pairwise Welch t-tests (unequal variances) between every two groups, Holm-corrected, with the
    difference of the means and its Welch confidence interval.

    groups: {label: sequence of values}. Pairs come in the mapping's own order (a before b as
    listed, like itertools.combinations). Each row:

    - "a", "b", "n_a", "n_b", "mean_a", "mean_b";
    - "t", "p", "df": the test, t = (mean_a - mean_b) / standard error, p two-sided, uncorrected;
    - "diff", "ci_low", "ci_high": the effect size, mean_b - mean_a, with its `level` (95 %) Welch CI;
    - "tested": whether the test is reported: both groups have at least `min_n` values (3: with 2 a
      group's variance has one degree of freedom and the test's df can fall to 1) and p is defined;
      "why" says why not;
    - "p_holm": p adjusted by Holm over the tested pairs of this call (the family); NaN if not tested;
      "family" (how many tests the family holds), "correction" ("holm").

    NaN values are dropped; a group with fewer than 2 values gives t = p = df = NaN. Two groups without
    any spread give t = +-inf, p = 0 if their means differ, NaN if not.
    """
    data = {label: _finite_1d(values) for label, values in groups.items()}
    out = []
    for a, b in itertools.combinations(data, 2):
        xa, xb = data[a], data[b]
        t, p, df = _welch(xa, xb)
        diff, lo, hi = welch_ci(xa, xb, level)
        small = min(len(xa), len(xb)) < min_n
        tested = not small and math.isfinite(p)
        why = "" if tested else (f"n < {min_n} per group" if small else "no spread in either group")
        out.append({"a": a, "b": b, "t": t, "p": p,
                    "mean_a": float(xa.mean()) if len(xa) else NAN,
                    "mean_b": float(xb.mean()) if len(xb) else NAN,
                    "n_a": int(len(xa)), "n_b": int(len(xb)), "df": df,
                    "diff": diff, "ci_low": lo if tested else NAN, "ci_high": hi if tested else NAN,
                    "tested": bool(tested), "why": why})
    adj = holm([r["p"] if r["tested"] else NAN for r in out])
    m = sum(r["tested"] for r in out)
    for r, q in zip(out, adj):
        r.update(p_holm=q, family=m, correction="holm", confidence=level)
    return out


# ----------------------------------------------------------------------------- settling
def settling_time(t, x, final=None, band=0.05, band_abs=None) -> float:
    """Time [s, from the first sample] after which x stays within the band around its final value.

    x: (n,) or (n, k) samples at times t (n,); for rows the distance ||x - final|| is used.
    final: the settled value; default the mean of the last 10 % of the samples.
    Band half-width: band_abs (in x's unit) if given, else band * ||final - x[0]|| (the step).
    The crossing is interpolated linearly between the last sample outside the band and the next.
    0 if x never leaves the band; NaN if the last sample is still outside it.
    Samples with a NaN are skipped.
    """
    t = np.asarray(t, dtype=float).ravel()
    x = _rows(x)
    if len(t) != len(x):
        raise ValueError(f"settling_time: {len(t)} times but {len(x)} samples")
    ok = np.isfinite(t) & np.all(np.isfinite(x), axis=1)
    t, x = t[ok], x[ok]
    if len(t) < 2:
        return NAN
    if final is None:
        final = x[-max(1, math.ceil(0.1 * len(x))):].mean(axis=0)
    final = np.broadcast_to(np.asarray(final, dtype=float), x.shape[1:])
    err = np.linalg.norm(x - final, axis=1)
    half = float(band_abs) if band_abs is not None else band * float(np.linalg.norm(final - x[0]))
    outside = np.nonzero(err > half)[0]
    if len(outside) == 0:
        return 0.0
    k = int(outside[-1])
    if k == len(err) - 1:
        return NAN
    frac = (err[k] - half) / (err[k] - err[k + 1])
    return float(t[k] + frac * (t[k + 1] - t[k]) - t[0])


# ----------------------------------------------------------------------------- obstacle
def penetration(contour_points_m, robot_radius_m, obstacle_xy_m, obstacle_radius_m, z_range_m) -> float:
    """Largest depth [m] by which the robot's outer contour enters a vertical cylinder; 0 if none.

    The contour at each centreline point (n, 3) is a horizontal circle of robot_radius_m (the
    seed reconstructs it around the centrally mounted sensor); only points with z inside
    z_range_m = (z_lo, z_hi) [m] count. For a point at horizontal distance d from the cylinder's
    axis the depth is robot_radius + obstacle_radius - d: how far that cross-section would have
    to move away from the axis to clear the obstacle.
    """
    p = np.asarray(contour_points_m, dtype=float).reshape(-1, 3)
    z_lo, z_hi = sorted(float(z) for z in z_range_m)
    ok = np.all(np.isfinite(p), axis=1) & (p[:, 2] >= z_lo) & (p[:, 2] <= z_hi)
    if not ok.any():
        return 0.0
    d = np.hypot(p[ok, 0] - obstacle_xy_m[0], p[ok, 1] - obstacle_xy_m[1])
    depth = float(robot_radius_m) + float(obstacle_radius_m) - d
    return float(max(0.0, depth.max()))
