"""Calibration's analysis: the modulus law E(p) from recorded bending tests (docs/protocols.md, "Bending
calibration"; thesis 4.2.2, Eq. 23-25), and the noise floor of a recorded tracking run.

Pure functions of recorded data; the runs themselves (bending run, dE refinement, tracking
before and after: `softcli calibrate`) are orchestrated by softcli.experiments.calibrate.

identify_modulus(points, robot_cfg)
    Per bending-test step, E* = argmin_E (theta_model(E, p) - theta_m)^2 (Eq. 23), solved by a
    bounded scalar search on the solver core with a constant-E robot, so that the model's E is
    exactly the candidate. The single- and dual-group curves are averaged per pressure and
    E(p) = a + b tanh(c - d p) is fitted by nonlinear least squares, with the parameter
    covariance s^2 (J^T J)^-1. What goes wrong is said, not hidden: missing readings,
    non-monotonic or saturating angles, tests that disagree, a fit that does not converge, an
    E(p) that goes non-positive.
modulus_dict, e_curve_kpa, robot_with_modulus
    The identified law as a config's `modulus:` section, its curve, a robot config using it.
noise_floor(run_dir, condition, robot_dict)
    What no model can remove from a tracking run's RMSE (tracker scatter, regulator resolution).
identify_stiffness_scale(points, robot_cfg)
    Absolute stiffness from the loaded stage (known tip weights at a few poses), given E(p):
    stiffness_scale s and axial_stiffness_scale a by nonlinear least squares on the measured tips
    (the deflections from each unloaded reference, and the unloaded tips themselves), with
    uncertainties s^2 (J^T J)^-1; a is fitted only where the data see it.

The bending angle is folded (acos of the tip tangent's z component, 0..180 deg) while a soft
robot at 2 bar bends past 180 deg; each step is therefore solved on both branches (theta_m and
360 - theta_m) and the branch whose model tip is nearer the measured tip is kept (without tip
positions: the branch whose E* continues the previous step's). Bends up to ~350 deg are followed;
E cannot be identified at p = 0 (nothing bends): those steps are skipped and E(0) is the fitted curve's
extrapolation from the lowest step.
"""
from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InfeasibleError, InputError

__all__ = ["identify_modulus", "unfold_bending_angles", "modulus_dict", "e_curve_kpa", "robot_with_modulus", "noise_floor", "PARAMS",
           "E_BOUNDS_KPA", "bending_rows", "loaded_rows", "identify_stiffness_scale", "robot_with_scales",
           "loaded_predictions", "SCALE_REL_SIGMA_MAX"]

E_BOUNDS_KPA = (20.0, 2000.0)  # the search interval of E* (the seed's robot: ~190-260 kPa)
SCAN_FACTOR = 1.25  # geometric step of the bracketing scan of E from stiff to soft
TIP_MISS_M = 0.01  # a model tip this far from the measured one: the step is not a plain bend
MIN_ANGLE_DEG = 1.0  # below this a step's angle is mostly noise: E* is not identified there
DROP_TOL_DEG = 1.0  # an angle this far below an earlier step of the same test is non-monotonic
SATURATION_RATIO = 0.25  # slope below this fraction of the test's low-pressure slope: saturation
PLANE_TOL_DEG = 5.0  # a bending plane this far off the commanded one is worth a warning
DISAGREE_PCT = 5.0  # a test whose E* is this far from the others of its kind is flagged
FLAT_PCT = 0.1  # E* scatter (RMS, % of E) below which E is taken as constant
F_FLAT = 3.0  # F statistic below which the tanh law is no better than a constant
FIT_RMS_WARN_PCT = 2.0  # the tanh law leaving residuals above this (of mean E) is worth a warning
PARAMS = ("a_kpa", "b_kpa", "c", "d_per_bar")


# =============================================================================================
# E* at one step: the solver core with a constant modulus
# =============================================================================================
def _as_config(robot_cfg):
    from ..config import RobotConfig, load_robot_config, robot_config_from_dict

    if robot_cfg is None or isinstance(robot_cfg, (str, Path)):
        return load_robot_config(robot_cfg)
    if isinstance(robot_cfg, RobotConfig):
        return robot_cfg
    if isinstance(robot_cfg, dict):
        return robot_config_from_dict(robot_cfg, "robot config")
    raise InputError(f"robot_cfg: expected a RobotConfig, a dict or a YAML path, got {type(robot_cfg).__name__}")


class _ConstantModulus:
    """The robot of `cfg` with a constant E that can be changed between solves.

    The packed modulus law of RobotModel (`elaw`) is edited in place at its constant-E slot
    (softcli.core.layout.ELAW_CONSTANT), which keeps the warm starts along a search and costs one
    forward solve (~30 us) per candidate; should the probe below find that slot not to set E, a
    fresh constant-E model is built per candidate instead (slower, same answer).
    """

    def __init__(self, cfg):
        from ..config import robot_config_from_dict
        from ..core.layout import ELAW_CONSTANT
        from ..model import RobotModel

        d = copy.deepcopy(cfg.to_dict())
        E0 = 200.0
        d["modulus"].update(law="constant", constant_kpa=E0, delta_kpa=0.0)
        (d.get("effects") or {}).pop("modulus_offset", None)  # the candidate E is the whole modulus
        self._cfg_dict = d
        self._make = lambda c: RobotModel(robot_config_from_dict(c, "calibration candidate"))
        self.model = self._make(d)
        self.G = self.model.n_groups
        self._fast = False
        self._slot = ELAW_CONSTANT
        try:
            probe = np.zeros(self.G)
            ok0 = abs(self.model.modulus_kpa(probe) - E0) < 1e-9
            self.model.elaw[ELAW_CONSTANT] = 321.0
            self._fast = ok0 and abs(self.model.modulus_kpa(probe) - 321.0) < 1e-9
        except Exception:  # pragma: no cover - the packed layout moved
            self._fast = False
        self.E = None
        self.set_e(E0)

    def set_e(self, e_kpa: float) -> None:
        if self.E == e_kpa:
            return
        if self._fast:
            self.model.elaw[self._slot] = e_kpa
        else:  # pragma: no cover - see the class docstring
            self._cfg_dict["modulus"]["constant_kpa"] = float(e_kpa)
            self.model = self._make(self._cfg_dict)
        self.E = e_kpa

    def bending_direction(self, P) -> np.ndarray | None:
        """Unit vector (x, y) the tip moves towards under pressures P: the fluid moment
        l = sum_g P_g A_c (r_k x e3) turned into curvature by E I (docs/model.md's constitutive law),
        then dt/ds = u x e3 = (l_y / I_yy, -l_x / I_xx) / E. None when nothing bends."""
        m = self.model
        P = np.asarray(P, float)
        gl = np.asarray(m.gl)[:, :2]
        l = P @ gl
        scale = float(np.abs(P) @ np.hypot(gl[:, 0], gl[:, 1]))
        if scale == 0.0 or float(np.hypot(l[0], l[1])) < 1e-9 * scale:  # balanced: no bending plane
            return None
        b = np.array([l[1] / m.Iyy, -l[0] / m.Ixx])
        return b / float(np.hypot(b[0], b[1]))

    def solve(self, e_kpa: float, P, b):
        """(bending angle in the plane of b [deg], tip [m], converged) at constant E, pressures P [bar].

        The angle is atan2(t . b, t_z) of the tip tangent t, in (-180, 180]; the caller unwraps it
        (it grows continuously as E falls), which is what lets it pass 180 deg, where the
        measured acos(R33) folds back.
        """
        self.set_e(e_kpa)
        r = self.model.forward(P)
        t = r.rotation[:, 2]
        a = math.degrees(math.atan2(float(t[0] * b[0] + t[1] * b[1]), float(t[2])))
        return a, r.tip, r.converged


def unfold_bending_angles(p, th_model, th):
    """Bending angles past 180 deg, as one test at rising pressure sweeps them.

    acos(R33) folds an angle past 180 deg back (a test that keeps bending reads 170, 178, 175,
    ...). Along the test (sorted by pressure p), the model's angle is unfolded (360 - theta) from
    the step where it turns back after passing 150 deg; each measured angle then takes the branch
    (theta or 360 - theta) nearer the model's. Returns (model, measured, whether anything was
    unfolded), in the order given. The CLI's summary and the report's figures both use this, so
    they quote the same angles.
    """
    order = np.argsort(np.asarray(p, float), kind="stable")
    tm = np.asarray(th_model, float).copy()
    t = np.asarray(th, float).copy()
    folded = np.zeros(len(tm), bool)
    peak = False
    for a, b in zip(order[:-1], order[1:]):
        if not peak and np.isfinite(tm[a]) and np.isfinite(tm[b]) and tm[a] > 150 and tm[b] < tm[a]:
            peak = True
        folded[b] = peak
    tm[folded] = 360.0 - tm[folded]
    alt = 360.0 - t
    use_alt = np.isfinite(tm) & (np.abs(alt - tm) < np.abs(t - tm))
    t[use_alt] = alt[use_alt]
    return tm, t, bool(folded.any())


def _unwrap(a: float, ref: float) -> float:
    """a + 360 k nearest ref."""
    return a + 360.0 * round((ref - a) / 360.0)


def _solve_branches(cm: _ConstantModulus, P, b, targets):
    """E* for each target angle (unfolded, in the plane of b): a stiff-to-soft scan of E brackets
    the crossing, then scipy's bounded scalar minimiser of (theta_model(E) - target)^2 on log E
    inside the bracket. Returns, per target, (E* or None, why-not or None, model tip)."""
    from scipy.optimize import minimize_scalar

    lo, hi = E_BOUNDS_KPA
    top = max(targets)
    Es, th, tips = [], [], []
    E = hi
    while True:
        a, tip, ok = cm.solve(E, P, b)
        if not ok:
            break
        a = _unwrap(a, th[-1] if th else 0.0)
        if th and a < th[-1] - 1e-6:  # the solver jumped to another equilibrium
            break
        Es.append(E)
        th.append(a)
        tips.append(tip)
        if a > top + 5.0 or E <= lo * (1 + 1e-12):
            break
        E = max(lo, E / SCAN_FACTOR)
    out = []
    for T in targets:
        if not th:
            out.append((None, "the solver does not converge for these pressures", None))
            continue
        if T < th[0]:
            out.append((None, f"the angle is smaller than the model gives at E = {hi:g} kPa", tips[0]))
            continue
        k = next((i for i in range(1, len(th)) if th[i] >= T), None)
        if k is None:
            out.append((None, f"the angle is larger than the model gives at E = {Es[-1]:.3g} kPa", tips[-1]))
            continue
        ref = 0.5 * (th[k] + th[k - 1])

        def f(x, T=T, ref=ref):
            return (_unwrap(cm.solve(math.exp(x), P, b)[0], ref) - T) ** 2

        res = minimize_scalar(f, bounds=(math.log(Es[k]), math.log(Es[k - 1])), method="bounded",
                              options={"xatol": 1e-6})
        Estar = float(math.exp(res.x))
        _, tip, _ = cm.solve(Estar, P, b)
        out.append((Estar, None, tip))
    return out


# =============================================================================================
# identification from the bending tests
# =============================================================================================
def _tanh(x, p):
    return x[0] + x[1] * np.tanh(x[2] - x[3] * p)


def _tanh_jac(x, p):
    t = np.tanh(x[2] - x[3] * p)
    s = 1.0 - t * t
    return np.column_stack([np.ones_like(p), t, x[1] * s, -x[1] * s * p])


def _step_table(points: pd.DataFrame, G: int) -> pd.DataFrame:
    """Normalise the points table: condition, test, P (G pressures), theta_deg, x, y, z."""
    df = points.copy()
    if "theta_deg" not in df.columns:
        raise InputError("points: no theta_deg column (the measured bending angle of each step)")
    pcols = [f"p{i + 1}_cmd" for i in range(G)]
    if all(c in df.columns for c in pcols):
        P = df[pcols].to_numpy(float)
    elif "pressure_bar" in df.columns and "groups" in df.columns:
        P = np.zeros((len(df), G))
        for i, (g, p) in enumerate(zip(df["groups"], df["pressure_bar"])):
            for ch in str(int(g)) if isinstance(g, (int, np.integer, float, np.floating)) else str(g):
                P[i, int(ch) - 1] = float(p)
    else:
        raise InputError(f"points: need the commanded pressures {', '.join(pcols)} "
                         "(or groups and pressure_bar)")
    n_on = (P > 0).sum(axis=1)
    if "test" not in df.columns:
        df["test"] = np.where(df.get("groups", pd.Series([""] * len(df))).astype(str).str.len() > 1, "dual", "single")
    if "condition" not in df.columns:
        df["condition"] = df["test"].astype(str) + "-" + df.get("groups", pd.Series(["?"] * len(df))).astype(str)
    if "pressure_bar" not in df.columns:
        df["pressure_bar"] = P.max(axis=1)
    for c in ("x", "y", "z"):
        if c not in df.columns:
            df[c] = np.nan
    df = df.reset_index(drop=True)
    df["_P"] = list(P)
    df["_n_on"] = n_on
    return df


def identify_modulus(points: pd.DataFrame, robot_cfg=None) -> dict:
    """E(p) = a + b tanh(c - d p) from bending-test steps (a calibration run's points.csv).

    points: one row per step with theta_deg (measured, folded 0..180 deg), the commanded
    pressures p1_cmd..pG_cmd (or groups + pressure_bar), and, when known, condition, test
    (single|dual) and the measured tip x, y, z [m] (used to pick the branch past 180 deg).
    robot_cfg: the robot whose geometry the model uses (RobotConfig, dict or YAML path).

    Returns a dict: the fitted a_kpa, b_kpa, c, d_per_bar (delta 0), their `uncertainty` (1 sigma)
    and `covariance`, `fit` (convergence, residuals), `curve` (per pressure: E* of the single and
    dual tests, their mean, the fit and its 1-sigma band), `steps` (every row: unfolded angle, E*,
    used or why not), `warnings` (plain sentences), `notes`. Raises InfeasibleError only when no
    step can be identified.
    """
    cfg = _as_config(robot_cfg)
    warnings: list[str] = []
    notes: list[str] = []
    steps = _modulus_per_step(bending_rows(points), cfg)
    _note_skipped_steps(steps, warnings, notes)
    _exclude_faulty_angles(steps, warnings)
    _check_bending_planes(steps, warnings)
    if not steps["used"].any():
        raise InfeasibleError("calibration: no bending step identifies E (" +
                              ("; ".join(warnings) if warnings else "no step with a measurable bending angle") + ")")
    _exclude_disagreeing_tests(steps, warnings)
    per_kind, e_mean = _average_single_and_dual(steps[steps["used"]], warnings)
    p_fit, e_fit_pts = e_mean.index.to_numpy(float), e_mean.to_numpy(float)
    x, resid, J, dof, fit = _fit_tanh_law(p_fit, e_fit_pts, cfg.modulus, warnings, notes)
    cov, sig = _parameter_covariance(resid, J, dof, warnings)
    _judge_fit_residuals(fit, resid, e_fit_pts, dof, warnings)
    e_grid, band, curve = _fitted_curve(x, cov, cfg, p_fit, per_kind, e_mean, warnings, notes)
    out = {"law": "tanh", **{k: float(v) for k, v in zip(PARAMS, x)}, "delta_kpa": 0.0,
           "uncertainty": {k: (float(v) if k in fit["free"] else None) for k, v in zip(PARAMS, sig)},
           "covariance": cov.tolist(), "fit": fit, "pressure": cfg.modulus.pressure,
           "e0_kpa": float(e_grid[0]), "e_min_kpa": float(e_grid.min()),
           "band_max_kpa": float(band.max()),
           "curve": curve, "steps": _records(steps), "warnings": warnings, "notes": notes}
    return out


def _modulus_per_step(points: pd.DataFrame, cfg) -> pd.DataFrame:
    """E* per step, on both branches of the folded angle; one row per step, `used` or a `note` why not."""
    cm = _ConstantModulus(cfg)
    G = cm.G
    df = _step_table(points, G)
    mean_law = cfg.modulus.pressure == "mean"
    rows = []
    far_m = max(TIP_MISS_M, 0.1 * cfg.robot.length_m)
    for cond, d in df.groupby("condition", sort=False):
        d = d.sort_values("pressure_bar", kind="stable")
        prev_e = None
        for _, r in d.iterrows():
            P = np.asarray(r["_P"], float)
            p_scalar = float(P.mean() if mean_law else P.max())
            row = {"condition": str(cond), "test": str(r["test"]), "pressure_bar": float(r["pressure_bar"]),
                   "p_scalar_bar": p_scalar, "theta_deg": float(r["theta_deg"]), "theta_unfolded_deg": float("nan"),
                   "e_kpa": float("nan"), "tip_miss_mm": float("nan"), "plane_error_deg": float("nan"), "far": False, "used": False, "note": ""}
            th = float(r["theta_deg"])
            if r["_n_on"] == 0 or p_scalar <= 0:
                row["note"] = "p = 0: nothing bends, E is unidentifiable"
            elif not np.isfinite(th):
                row["note"] = "no tracker reading"
            elif th < MIN_ANGLE_DEG:
                row["note"] = f"angle below {MIN_ANGLE_DEG:g} deg: mostly noise"
            elif r["_n_on"] >= G or cm.bending_direction(P) is None:
                row["note"] = "all groups pressurised: no bending plane"
            else:
                targets = [th, 360.0 - th]  # folded at 180 deg: both branches
                sols = _solve_branches(cm, P, cm.bending_direction(P), targets)
                meas = np.array([r["x"], r["y"], r["z"]], float)
                ok = [(T, s) for T, s in zip(targets, sols) if s[0] is not None]
                if not ok:
                    row["note"] = sols[0][1]
                else:
                    # the branch: the one whose model tip is nearer the measured tip; when the tip is
                    # unknown or neither is near it, the one whose E* is nearer the previous step's
                    # (E(p) is smooth); at the first step, the unfolded one
                    T, s = ok[0]
                    if len(ok) > 1:
                        miss = [_plane_distance(ts[1][2], meas) for ts in ok]
                        if np.all(np.isfinite(meas)) and min(miss) <= far_m:
                            T, s = ok[int(np.argmin(miss))]
                        elif prev_e is not None:
                            T, s = min(ok, key=lambda ts: abs(math.log(ts[1][0] / prev_e)))
                    miss = _plane_distance(s[2], meas) if np.all(np.isfinite(meas)) else 0.0
                    bdir = cm.bending_direction(P)
                    if np.all(np.isfinite(meas)) and math.hypot(meas[0], meas[1]) > 0.02 * cfg.robot.length_m:
                        az = math.degrees(math.atan2(bdir[0] * meas[1] - bdir[1] * meas[0],
                                                     bdir[0] * meas[0] + bdir[1] * meas[1]))
                        row["plane_error_deg"] = az
                    row.update(theta_unfolded_deg=T, e_kpa=s[0], used=True, tip_miss_mm=miss * 1e3,
                               far=miss > far_m)
                    prev_e = s[0]
            row["groups_on"] = tuple(int(g) for g in np.flatnonzero(P > 0))
            rows.append(row)
    return pd.DataFrame(rows)


def _note_skipped_steps(steps: pd.DataFrame, warnings: list, notes: list) -> None:
    """Say which steps could not be identified (p = 0, no reading, too small an angle, out of bounds)."""
    n_zero = int((steps["note"].str.startswith("p = 0")).sum())
    if n_zero:
        notes.append(f"{n_zero} step(s) at p = 0 skipped: nothing bends, so E is unidentifiable there; "
                     "E(p) below the lowest identified pressure is the fitted curve's extrapolation")
    for note, what in (("no tracker reading", "no tracker reading (a missing sensor, or the tool out of the "
                        "measurement volume)"), ("angle below", f"an angle below {MIN_ANGLE_DEG:g} deg "
                        "(too little bending to identify E)")):
        bad = steps[steps["note"].str.startswith(note)]
        for cond, d in bad.groupby("condition", sort=False):
            warnings.append(f"{cond}: {what} at p = {_plist(d['pressure_bar'])} bar; those steps are skipped")
    for cond, d in steps[steps["note"].str.startswith("the angle is")].groupby("condition", sort=False):
        warnings.append(f"{cond}: at p = {_plist(d['pressure_bar'])} bar {d['note'].iloc[0]} "
                        f"(E* outside {E_BOUNDS_KPA[0]:g}..{E_BOUNDS_KPA[1]:g} kPa); those steps are skipped")


def _exclude_faulty_angles(steps: pd.DataFrame, warnings: list) -> None:
    """Per test: non-monotonic and saturating angles, and tips far from the model, leave the fit."""
    for cond, d in steps.groupby("condition", sort=False):
        idx = d.index[d["used"]]
        if len(idx) == 0:
            continue
        raw = steps.loc[idx, "theta_unfolded_deg"].to_numpy()
        p = steps.loc[idx, "pressure_bar"].to_numpy()
        peak = np.maximum.accumulate(raw)
        drop = raw < peak - DROP_TOL_DEG
        if drop.any():
            k = int(np.argmax(drop))
            j = int(np.argmax(raw[:k + 1] == peak[k]))
            warnings.append(
                f"{cond}: the bending angle is non-monotonic: it falls from {peak[k]:.1f} deg at {p[j]:g} bar "
                f"to {raw[k]:.1f} deg at {p[k]:g} bar (a sensor that slipped or lost the tool, a chamber that "
                f"leaks or burst{', or a bend past a full turn, which the angle cannot follow' if peak[k] > 300 else ''}); "
                f"{int(drop.sum())} step(s) below the earlier peak are excluded from the fit")
            steps.loc[idx[drop], ["used", "note"]] = [False, "non-monotonic"]
            keep = ~drop
            idx, raw, p = idx[keep], raw[keep], p[keep]
        if len(raw) >= 4:
            pz = np.concatenate([[0.0], p])
            rz = np.concatenate([[0.0], raw])
            slope = np.diff(rz) / np.maximum(np.diff(pz), 1e-12)
            ref = float(np.median(slope[:3]))
            flat = slope < SATURATION_RATIO * ref
            # a plateau: two or more consecutive flat steps
            start = next((i for i in range(1, len(flat) - 1) if flat[i] and flat[i + 1]), None)
            if ref > 0 and start is not None:
                warnings.append(
                    f"{cond}: the bending angle saturates at {raw[start - 1]:.1f}-{raw[start:].max():.1f} deg from "
                    f"{p[start]:g} bar on (it rises {max(0.0, slope[start:].mean()):.3g} deg/bar against {ref:.3g} "
                    "deg/bar at low pressure: a leaking chamber or a regulator at its limit, or a sensor that stops "
                    f"following); {len(raw) - start} step(s) from {p[start]:g} bar are excluded from the fit")
                steps.loc[idx[start:], ["used", "note"]] = [False, "saturated"]
    far = steps["used"] & steps["far"]
    for cond, d in steps[far].groupby("condition", sort=False):
        warnings.append(f"{cond}: at p = {_plist(d['pressure_bar'])} bar the model that matches the angle puts the "
                        f"tip {d['tip_miss_mm'].min():.0f}-{d['tip_miss_mm'].max():.0f} mm from the measured tip in "
                        "the bending plane (the robot bends past a full turn, carries a load the model lacks, or "
                        "the angle reading is wrong); those steps are skipped")
    steps.loc[far, ["used", "note"]] = [False, "tip far from the model"]


def _check_bending_planes(steps: pd.DataFrame, warnings: list) -> None:
    """The angle and E* do not depend on the bending plane, but where it points says something."""
    plane = steps[steps["used"]].groupby("condition", sort=False)["plane_error_deg"].median().dropna()
    if len(plane) >= 2:
        common = float(np.median(plane))
        if abs(common) > PLANE_TOL_DEG:
            warnings.append(f"every test bends about {common:+.0f} deg (about +z) off its commanded plane: the "
                            "tracker frame is rotated against the base (registration) or the chamber layout is "
                            "rotated; E* does not depend on it (softcli diagnose can fit either)")
        for cond, az in plane.items():
            if abs(az - common) > PLANE_TOL_DEG:
                warnings.append(f"{cond}: bends {az - common:+.0f} deg off the plane of the other tests: its groups "
                                "deliver unequal bending (a leaking chamber, a blocked line or a regulator off)")


def _exclude_disagreeing_tests(steps: pd.DataFrame, warnings: list) -> None:
    """Tests whose E* disagrees with the others of their kind leave the average."""
    used = steps[steps["used"]]
    # A weak group (a leaking chamber, a blocked line) shows in its single test and in both dual
    # tests that use it: the singles are judged first against their median (robust to one bad
    # group), the duals that use a flagged group are put aside, the rest judged among themselves.
    key = "p_scalar_bar"

    def judge(dk, kind):
        conds = list(dict.fromkeys(dk["condition"]))
        if len(conds) < 2:
            return {}, conds
        med = dk.groupby(key)["e_kpa"].transform("median")
        dev = ((dk["e_kpa"] / med - 1.0) * 100.0).groupby(dk["condition"]).median()
        return {c: float(dev[c]) for c in conds if abs(dev[c]) > DISAGREE_PCT}, conds

    bad_groups: set[int] = set()
    for kind in ("single", "dual") + tuple(k for k in used["test"].unique() if k not in ("single", "dual")):
        dk = steps[steps["used"] & (steps["test"] == kind)]
        if dk.empty:
            continue
        conds = list(dict.fromkeys(dk["condition"]))
        via = {c: sorted(set(dk.loc[dk["condition"] == c, "groups_on"].iloc[0]) & bad_groups) for c in conds}
        aside = [c for c in conds if via[c]]
        if aside and len(aside) < len(conds):
            for c in aside:
                steps.loc[(steps["condition"] == c) & steps["used"], ["used", "note"]] = [False, "uses a weak group"]
                warnings.append(f"{c}: uses group {', '.join(str(g + 1) for g in via[c])}, flagged by its single "
                                "test; excluded from the average")
            dk = dk[~dk["condition"].isin(aside)]
        flagged, conds = judge(dk, kind)
        drop = len(flagged) < len(conds)
        for c, dev in flagged.items():
            if drop:
                steps.loc[(steps["condition"] == c) & steps["used"], ["used", "note"]] = [False, "disagrees"]
                if kind == "single":
                    bad_groups |= set(dk.loc[dk["condition"] == c, "groups_on"].iloc[0])
            warnings.append(
                f"{c}: its E* is {abs(dev):.1f} % {'above' if dev > 0 else 'below'} the other {kind} tests "
                f"(the group(s) {'deliver less' if dev > 0 else 'deliver more'} bending than commanded: a leaking "
                f"chamber, a blocked line or a regulator off); "
                + ("excluded from the average" if drop else "kept: no test of this kind agrees with another"))


def _average_single_and_dual(used: pd.DataFrame, warnings: list):
    """E* per pressure of the single and the dual tests (columns), and their mean."""
    key = "p_scalar_bar"
    per_kind = used.groupby(["test", key])["e_kpa"].mean().unstack(0)
    e_mean = per_kind.mean(axis=1)
    if {"single", "dual"} <= set(per_kind.columns):
        both = per_kind[["single", "dual"]].dropna()
        if len(both):
            gap = float(np.median(both["single"] / both["dual"] - 1.0) * 100.0)
            if abs(gap) > DISAGREE_PCT:
                warnings.append(
                    f"the single-group tests give an E* {abs(gap):.1f} % {'above' if gap > 0 else 'below'} the "
                    "dual-group tests: the averaged E(p) is a compromise between them (the seed saw the same); "
                    "the dE refinement on tracking absorbs what is common")
    return per_kind, e_mean


def _fit_tanh_law(p_fit, e_fit_pts, m, warnings: list, notes: list):
    """E(p) = a + b tanh(c - d p) by least squares (or a constant, or only a): x, residuals,
    the Jacobian of the free parameters, degrees of freedom, and what the fit did."""
    from scipy.optimize import least_squares

    starts = []
    if m.law == "tanh":
        starts.append(np.array([m.a_kpa + m.delta_kpa, m.b_kpa, m.c, m.d_per_bar], float))
    span = max(float(p_fit.max() - p_fit.min()), 1e-3)
    pm = 0.5 * float(p_fit.max() + p_fit.min())
    amp = 0.5 * float(e_fit_pts[0] - e_fit_pts[-1]) if len(e_fit_pts) > 1 else 0.0
    starts.append(np.array([float(e_fit_pts.mean()), amp / math.tanh(1.0) if amp else 1.0, 2.0 * pm / span, 2.0 / span]))
    lb = np.array([0.0, -1e5, -20.0, 0.0])
    ub = np.array([1e5, 1e5, 20.0, 50.0])
    n = len(p_fit)
    fit = {"n_points": int(n), "pressures_bar": [float(p_fit.min()), float(p_fit.max())]}
    e_bar = float(e_fit_pts.mean())
    ssr_const = float(((e_fit_pts - e_bar) ** 2).sum())
    flat = ssr_const / n < (FLAT_PCT / 100.0 * e_bar) ** 2
    best = None
    if n >= 5 and not flat:
        for x0 in starts:
            x0 = np.clip(x0, lb + 1e-9, ub - 1e-9)
            r = least_squares(lambda x: _tanh(x, p_fit) - e_fit_pts, x0, jac=lambda x: _tanh_jac(x, p_fit),
                              bounds=(lb, ub), x_scale="jac", method="trf", xtol=1e-10, ftol=1e-10, gtol=1e-10,
                              max_nfev=5000)
            if best is None or (r.success and (not best.success or r.cost < best.cost)):
                best = r
        ssr_t = float(2.0 * best.cost)
        # is the tanh law significantly better than a constant? (an F test on 3 extra parameters)
        F = ((ssr_const - ssr_t) / 3.0) / (ssr_t / (n - 4)) if ssr_t > 0 else float("inf")
        flat = F < F_FLAT
    if best is not None and not flat:
        x = best.x
        resid = best.fun
        J = _tanh_jac(x, p_fit)
        dof = n - 4
        fit.update(converged=bool(best.success), message=str(best.message), nfev=int(best.nfev),
                   free=list(PARAMS), law="tanh")
        if not best.success:
            warnings.append(f"the E(p) fit did not converge ({best.message}): the parameters are the last iterate")
        at_bound = [PARAMS[i] for i in range(4) if min(x[i] - lb[i], ub[i] - x[i]) < 1e-6 * (1 + abs(x[i]))]
        if at_bound:
            warnings.append(f"the E(p) fit ends on a bound of {', '.join(at_bound)}: the tanh law is stretched "
                            "to fit these data")
    elif flat:
        # E does not vary with p (within the scatter): a constant, written as the tanh law with b = 0
        x = np.array([e_bar, 0.0, starts[0][2], starts[0][3]])
        resid = e_fit_pts - e_bar
        J = np.ones((n, 1))
        dof = n - 1
        fit.update(converged=True, message="constant: E* does not vary with pressure", nfev=0, free=["a_kpa"],
                   law="constant")
        notes.append(f"E* does not vary with pressure beyond its scatter ({100 * math.sqrt(ssr_const / n) / e_bar:.2g} % "
                     f"RMS): E = {e_bar:.1f} kPa, written as the tanh law with b = 0 (c and d play no part)")
    else:
        # too few steps for four parameters: keep the config's shape, identify the level a
        shape = starts[0]
        x = shape.copy()
        x[0] = float(np.mean(e_fit_pts - shape[1] * np.tanh(shape[2] - shape[3] * p_fit)))
        resid = _tanh(x, p_fit) - e_fit_pts
        J = _tanh_jac(x, p_fit)[:, :1]
        dof = n - 1
        fit.update(converged=True, message="only a fitted: fewer than 5 pressures", nfev=0, free=["a_kpa"],
                   law="tanh")
        warnings.append(f"only {n} identified pressure(s): too few for the four tanh parameters; b, c, d are "
                        "kept from the config and only a is fitted")
    return x, resid, J, dof, fit


def _parameter_covariance(resid, J, dof, warnings: list):
    """s^2 (J^T J)^-1 over the free parameters, padded to 4 x 4; and the 1-sigma of each."""
    s2 = float(resid @ resid / dof) if dof > 0 else float("nan")
    cov = np.full((4, 4), np.nan)
    k = J.shape[1]
    if dof > 0:
        try:
            cov_k = s2 * np.linalg.inv(J.T @ J)
            cov = np.zeros((4, 4)) if k < 4 else cov_k
            if k < 4:
                cov[:k, :k] = cov_k
        except np.linalg.LinAlgError:
            warnings.append("the E(p) fit's Jacobian is singular: the parameter uncertainties are unknown")
    sig = np.sqrt(np.clip(np.diag(cov), 0, None)) if np.all(np.isfinite(np.diag(cov))) else np.full(4, np.nan)
    return cov, sig


def _judge_fit_residuals(fit: dict, resid, e_fit_pts, dof, warnings: list) -> None:
    """Record the fit's RMS residual; warn when the tanh law does not describe the data."""
    rms = float(np.sqrt(np.mean(resid**2)))
    fit.update(rms_kpa=rms, rms_pct=100.0 * rms / float(np.mean(e_fit_pts)), dof=int(dof))
    if fit["rms_pct"] > FIT_RMS_WARN_PCT:
        warnings.append(f"the tanh law leaves residuals of {fit['rms_pct']:.1f} % RMS of E: the modulus does not "
                        "follow a + b tanh(c - d p) over these pressures (or some steps are faulty)")


def _fitted_curve(x, cov, cfg, p_fit, per_kind, e_mean, warnings: list, notes: list):
    """The law over 0..p_max with its 1-sigma band (positivity checked), and per identified pressure."""
    p_max = float(cfg.robot.pressure_max_bar)
    grid = np.linspace(0.0, p_max, 201)
    e_grid = _tanh(x, grid)
    Jg = _tanh_jac(x, grid)
    band = np.sqrt(np.clip(np.einsum("ij,jk,ik->i", Jg, np.nan_to_num(cov), Jg), 0, None))
    if not np.all(e_grid > 0):
        k0 = int(np.argmax(e_grid <= 0))
        warnings.append(f"the fitted E(p) goes non-positive in 0..{p_max:g} bar (E({grid[k0]:.3g} bar) = "
                        f"{e_grid[k0]:.4g} kPa): no robot config can use it")
    if p_fit.min() > 0:
        notes.append(f"E(p) is identified from {p_fit.min():g} to {p_fit.max():g} bar; below "
                     f"{p_fit.min():g} bar it is extrapolated (E(0) = {_tanh(x, np.array([0.0]))[0]:.1f} "
                     f"+/- {band[0]:.1f} kPa)")
    curve = []
    for p in p_fit:
        row = {"pressure_bar": float(p)}
        for kind in ("single", "dual"):
            v = per_kind[kind].get(p, np.nan) if kind in per_kind.columns else np.nan
            row[f"e_{kind}_kpa"] = float(v)
        row["e_mean_kpa"] = float(e_mean[p])
        row["e_fit_kpa"] = float(_tanh(x, np.array([p]))[0])
        Jp = _tanh_jac(x, np.array([p]))[0]
        row["e_fit_sigma_kpa"] = float(math.sqrt(max(0.0, Jp @ np.nan_to_num(cov) @ Jp)))
        curve.append(row)
    return e_grid, band, curve


def _plane_distance(a, b) -> float:
    """Distance of two tip positions in (lateral distance from the axis, z): blind to the azimuth,
    which a rotated tracker frame or an unequal pair of groups changes without changing E*."""
    return float(math.hypot(math.hypot(a[0], a[1]) - math.hypot(b[0], b[1]), a[2] - b[2]))


def _plist(values) -> str:
    v = [f"{float(x):g}" for x in values]
    return ", ".join(v) if len(v) <= 6 else ", ".join(v[:3]) + ", ..., " + v[-1]


def _records(df: pd.DataFrame) -> list[dict]:
    out = []
    for rec in df.to_dict("records"):
        out.append({k: (None if isinstance(v, float) and not math.isfinite(v) else
                        (bool(v) if isinstance(v, (bool, np.bool_)) else v)) for k, v in rec.items()})
    return out


def modulus_dict(ident: dict, delta_kpa: float = 0.0, pressure: str = "max") -> dict:
    """The `modulus:` section of a robot config for an identified law plus an offset."""
    return {"law": "tanh", "a_kpa": float(ident["a_kpa"]), "b_kpa": float(ident["b_kpa"]),
            "c": float(ident["c"]), "d_per_bar": float(ident["d_per_bar"]), "delta_kpa": float(delta_kpa),
            "constant_kpa": None, "pressure": ident.get("pressure", pressure)}


def e_curve_kpa(modulus: dict, p_bar) -> np.ndarray:
    """E(p) [kPa] of a `modulus:` dict (tanh or constant law, with its delta)."""
    p = np.asarray(p_bar, dtype=float)
    if modulus.get("law", "tanh") == "constant":
        return np.full_like(p, float(modulus["constant_kpa"]) + float(modulus.get("delta_kpa", 0.0)))
    return (float(modulus["a_kpa"]) + float(modulus["b_kpa"]) * np.tanh(float(modulus["c"]) - float(modulus["d_per_bar"]) * p)
            + float(modulus.get("delta_kpa", 0.0)))


# =============================================================================================
# a robot config with a given modulus law
# =============================================================================================


def robot_with_modulus(base: dict, modulus: dict) -> dict:
    """The robot config dict `base` with the modulus law `modulus` (validated: a ConfigError if
    E(p) <= 0 somewhere in range); a modulus_offset effect is dropped, delta_kpa carries it."""
    from ..config import robot_config_from_dict

    d = copy.deepcopy(base)
    d["modulus"] = dict(modulus)
    eff = dict(d.get("effects") or {})
    eff.pop("modulus_offset", None)  # absorbed in delta_kpa
    d["effects"] = eff
    return robot_config_from_dict(d, "calibrated robot").to_dict()  # validated: E(p) > 0 in range


# =============================================================================================
# noise floor of a tracking run
# =============================================================================================
def _find_key(d, key):
    if isinstance(d, dict):
        if key in d:
            return d[key]
        for v in d.values():
            r = _find_key(v, key)
            if r is not None:
                return r
    return None


def noise_floor(run_dir, condition: str, robot_dict: dict, average_samples: int = 5) -> dict:
    """What no model can remove from a tracking RMSE [mm], from the run's own data.

    measurement: the tracker scatter of the averaged samples, sqrt(mean over waypoints of
    sum over axes var / n); quantisation: the tip moves between the commanded pressures and the
    regulator's resolution (when the run's rig reports one), by the model's forward solve.
    total = sqrt(measurement^2 + quantisation^2).
    """
    import yaml

    from ..config import robot_config_from_dict
    from ..model import RobotModel

    run_dir = Path(run_dir)
    log = pd.read_csv(run_dir / "log.csv")
    log = log[(log["condition"] == condition) & (log["valid"] == 1)]
    var = []
    for _, d in log.groupby("point"):
        d = d.tail(average_samples)
        if len(d) > 1:
            var.append(float(d[["x", "y", "z"]].var(ddof=1).sum()) / len(d))
    meas = math.sqrt(float(np.mean(var))) * 1e3 if var else float("nan")
    res = None
    try:
        meta = yaml.safe_load((run_dir / "run.yaml").read_text())
        res = _find_key(meta.get("rig", {}), "resolution_bar")
    except (OSError, yaml.YAMLError):
        pass
    quant = 0.0
    if res:
        pts = pd.read_csv(run_dir / "points.csv")
        pts = pts[pts["condition"] == condition]
        model = RobotModel(robot_config_from_dict(robot_dict))
        pc = [c for c in pts.columns if c.startswith("p") and c.endswith("_cmd")]
        P = pts[pc].to_numpy(float)
        Pr = np.clip(np.round(P / res) * res, 0.0, model.pressure_max_bar)
        a = model.forward_batch(P).tips
        b = model.forward_batch(Pr).tips
        quant = float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1)))) * 1e3
    return {"total_mm": float(math.hypot(meas, quant)), "measurement_mm": meas, "quantisation_mm": quant,
            "resolution_bar": float(res) if res else None}


# =============================================================================================
# absolute stiffness: stiffness_scale and axial_stiffness_scale from the loaded stage
# =============================================================================================
LOADED_TEST = "loaded"  # the `test` of the loaded stage's rows (experiments.kinds.calibration)
SCALE_BOUNDS = {"stiffness_scale": (0.05, 20.0), "axial_stiffness_scale": (0.05, 50.0)}
SCALE_REL_SIGMA_MAX = 0.05  # a scale whose 1-sigma exceeds this fraction of it is not identified
SCALE_CORR_MAX = 0.98  # |correlation| of s and a above this: the data cannot tell them apart


def bending_rows(points: pd.DataFrame) -> pd.DataFrame:
    """The bending-test rows of a calibration run's points (the loaded stage's rows left out)."""
    if "test" not in points.columns:
        return points
    return points[points["test"].astype(str) != LOADED_TEST]


def loaded_rows(points: pd.DataFrame) -> pd.DataFrame:
    """The loaded stage's rows that measured something (a load source, a tracker reading)."""
    if "test" not in points.columns:
        return points.iloc[:0]
    d = points[points["test"].astype(str) == LOADED_TEST]
    if "load_source" in d.columns:
        d = d[pd.to_numeric(d["load_source"], errors="coerce") == 1]
    return d


def robot_with_scales(base: dict, scales: dict) -> dict:
    """The robot config dict `base` with effects stiffness_scale / axial_stiffness_scale set to
    the given factors (a None factor leaves that effect as `base` has it)."""
    d = copy.deepcopy(base)
    eff = dict(d.get("effects") or {})
    for name, f in scales.items():
        if f is not None:
            eff[name] = {"factor": float(f)}
    d["effects"] = eff
    return d


def _config_scale(robot_dict: dict, name: str) -> float:
    return float(((robot_dict.get("effects") or {}).get(name) or {}).get("factor", 1.0))


def _loaded_arrays(rows: pd.DataFrame, G: int):
    """Per loaded row: delivered pressures [bar] (the regulators' readings p*_meas, else the command),
    tip force [N], measured tip [m]; and the groups (condition) with each one's reference row."""
    d = rows.reset_index(drop=True)
    pm = [f"p{i + 1}_meas" for i in range(G)]
    pc = [f"p{i + 1}_cmd" for i in range(G)]
    P = d[pc].to_numpy(float)
    if all(c in d.columns for c in pm):
        Pm = d[pm].to_numpy(float)
        P = np.where(np.isfinite(Pm), Pm, P)
    F = d[["fx_n", "fy_n", "fz_n"]].to_numpy(float)
    X = d[["x", "y", "z"]].to_numpy(float)
    groups = []
    for _, g in d.groupby("condition", sort=False):
        g = g.sort_values("point")
        idx = g.index.to_numpy()
        ref = idx[np.argmin(np.abs(g["load_g"].to_numpy(float)))]
        groups.append((int(ref), [int(i) for i in idx if i != ref]))
    return P, F, X, groups


def loaded_predictions(robot_dict: dict, P, F, groups, scales: dict) -> tuple[np.ndarray, int]:
    """Model tips [m] of the loaded rows with the given scale factors; and how many solves did
    not converge. Each group is solved from its unloaded reference (cold) up its weights (warm),
    as the weights went on: a continuation, never a jump to another equilibrium."""
    from ..config import robot_config_from_dict
    from ..model import RobotModel

    m = RobotModel(robot_config_from_dict(robot_with_scales(robot_dict, scales), "loaded-stage candidate"))
    tips = np.full((len(P), 3), np.nan)
    bad = 0
    for ref, rest in groups:
        for k, i in enumerate([ref] + rest):
            r = m.forward(np.clip(P[i], 0.0, m.pressure_max_bar), tip_force=F[i], warm=k > 0)
            if not r.converged:
                r = m.forward(np.clip(P[i], 0.0, m.pressure_max_bar), tip_force=F[i], warm=False)
                bad += not r.converged
            tips[i] = r.tip
    return tips, bad


def _loaded_residuals(tips, X, groups) -> np.ndarray:
    """Measured minus model [m]: each loaded tip's deflection from its group's unloaded tip, and
    the unloaded tips themselves (they see the elongation under pressure, hence E A)."""
    out = []
    for ref, rest in groups:
        out.append(X[ref] - tips[ref])
        for i in rest:
            out.append((X[i] - X[ref]) - (tips[i] - tips[ref]))
    return np.concatenate(out) if out else np.zeros(0)


def identify_stiffness_scale(points: pd.DataFrame, robot_cfg, axial: str | bool = "auto",
                             reference_scales: dict | None = None) -> dict:
    """stiffness_scale s (and axial_stiffness_scale a where the data see it) from the loaded stage.

    points: a calibration run's points (the loaded stage's rows are used: load_g, fx_n..fz_n,
    the measured tip x, y, z, the delivered pressures p1_meas..pG_meas or the commanded p1_cmd..).
    robot_cfg: the robot with the identified E(p) (dict, RobotConfig or path); the fit is of the
    scales given that E(p), because the loaded deflections depend on E(p) times the scale.
    axial: "auto" (fit a, keep it only if identified), True (always report it), False (fix a at
    the config's value). reference_scales: the scales per_condition's "model_before" uses
    (default: the config's).

    Least squares over x = (ln s, ln a) of the residuals of _loaded_residuals (scipy trf); the
    covariance s_r^2 (J^T J)^-1 from a central-difference Jacobian at the optimum, s_r^2 =
    SSR / (n - k). A scale is `identified` when its relative 1-sigma is at most 5 % (and, for two,
    their correlation below 0.98) and it is not on a bound. Returns {"scales": {name: {factor,
    sigma, identified, why}}, "fit": {...}, "per_condition": [...], "warnings", "notes"}.
    """
    from scipy.optimize import least_squares

    cfg = _as_config(robot_cfg)
    base = cfg.to_dict()
    rows = loaded_rows(points)
    rows = rows[np.isfinite(rows[["x", "y", "z"]].to_numpy(float)).all(axis=1)] if len(rows) else rows
    warnings: list[str] = []
    notes: list[str] = []
    if rows.empty or not (pd.to_numeric(rows["load_g"], errors="coerce") > 0).any():
        raise InfeasibleError("absolute stiffness: the loaded stage has no measured tip under a load")
    G = len(cfg.chambers.groups)
    P, F, X, groups = _loaded_arrays(rows, G)
    groups = [(r, rest) for r, rest in groups if rest]
    names = ["stiffness_scale", "axial_stiffness_scale"]
    prior = {n: _config_scale(base, n) for n in names}

    def run(free: list[str]):
        lb = np.log([SCALE_BOUNDS[n][0] for n in free])
        ub = np.log([SCALE_BOUNDS[n][1] for n in free])
        x0 = np.clip(np.log([prior[n] for n in free]), lb + 1e-6, ub - 1e-6)
        fails = [0]

        def res(x):
            sc = {**prior, **{n: float(np.exp(v)) for n, v in zip(free, x)}}
            tips, bad = loaded_predictions(base, P, F, groups, sc)
            fails[0] = bad
            return _loaded_residuals(tips, X, groups)

        r = least_squares(res, x0, bounds=(lb, ub), method="trf", x_scale=1.0, diff_step=1e-4,
                          xtol=1e-8, ftol=1e-10, gtol=1e-10, max_nfev=200)
        x = r.x
        h = 1e-3
        J = np.empty((len(r.fun), len(free)))
        for k in range(len(free)):
            e = np.zeros(len(free))
            e[k] = h
            J[:, k] = (res(x + e) - res(x - e)) / (2 * h)
        fun = res(x)
        n, k = len(fun), len(free)
        dof = n - k
        s2 = float(fun @ fun / dof) if dof > 0 else float("nan")
        try:
            cov = s2 * np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            cov = np.full((k, k), np.inf)
        return {"free": free, "x": x, "cov": cov, "fun": fun, "dof": dof, "s2": s2, "result": r,
                "fails": fails[0], "on_bound": [nm for nm, v, a, b in zip(free, x, lb, ub) if min(v - a, b - v) < 1e-4]}

    def judge(fit, name):
        i = fit["free"].index(name)
        f = float(np.exp(fit["x"][i]))
        sd_log = float(np.sqrt(fit["cov"][i, i])) if np.isfinite(fit["cov"][i, i]) and fit["cov"][i, i] >= 0 else float("inf")
        why = None
        if not np.isfinite(sd_log) or sd_log > SCALE_REL_SIGMA_MAX:
            why = (f"its 1-sigma is {100 * sd_log:.0f} % of it (more than {100 * SCALE_REL_SIGMA_MAX:g} %)"
                   if np.isfinite(sd_log) else "the data do not change with it (a singular Jacobian)")
        elif name in fit["on_bound"]:
            why = f"the fit ends on its bound ({f:.3g}; allowed {SCALE_BOUNDS[name][0]:g} to {SCALE_BOUNDS[name][1]:g})"
        elif len(fit["free"]) == 2:
            c = fit["cov"]
            rho = float(c[0, 1] / np.sqrt(c[0, 0] * c[1, 1]))
            if abs(rho) > SCALE_CORR_MAX:
                why = f"it is {rho:+.3f} correlated with the other scale: the data cannot tell them apart"
        return {"factor": f, "sigma": f * sd_log if np.isfinite(sd_log) else None,
                "rel_sigma_pct": 100 * sd_log if np.isfinite(sd_log) else None, "identified": why is None, "why": why}

    fit_axial = axial is True or axial == "auto"
    fit = run(names if fit_axial else names[:1])
    scales = {n: judge(fit, n) for n in fit["free"]}
    if fit_axial and axial == "auto" and not scales["axial_stiffness_scale"]["identified"]:
        seen = scales["axial_stiffness_scale"]
        notes.append(f"axial_stiffness_scale is not seen by these loads and poses ({seen['why']}): it is not "
                     f"identified, and is kept at the config's {prior['axial_stiffness_scale']:g}; stiffness_scale is "
                     "fitted alone (vertical loads at a bent pose and poses with every group pressurised see it)")
        fit = run(names[:1])
        scales = {"stiffness_scale": judge(fit, "stiffness_scale"),
                  "axial_stiffness_scale": {**seen, "identified": False, "fitted_jointly": True}}
    elif not fit_axial:
        scales["axial_stiffness_scale"] = {"factor": prior["axial_stiffness_scale"], "sigma": None,
                                           "rel_sigma_pct": None, "identified": False, "why": "not fitted (axial: false)"}
    if not scales["stiffness_scale"]["identified"]:
        warnings.append(f"stiffness_scale is not identified by the loaded stage ({scales['stiffness_scale']['why']}): "
                        "use heavier weights, more poses or repeats")
    if fit["fails"]:
        warnings.append(f"{fit['fails']} model solve(s) of the loaded stage did not converge at the fitted scales")
    if not fit["result"].success:
        warnings.append(f"the stiffness-scale fit did not converge ({fit['result'].message})")
    per_cond = _loaded_per_condition(rows.reset_index(drop=True), base, P, F, X, groups,
                                     {n: v["factor"] if v["identified"] or n == "stiffness_scale" else prior[n]
                                      for n, v in scales.items()}, {**prior, **(reference_scales or {})})
    fun = fit["fun"]
    rms = float(np.sqrt(np.mean(fun**2))) * 1e3 if len(fun) else float("nan")
    return {"scales": scales, "prior": prior,
            "fit": {"free": fit["free"], "n_residuals": int(len(fun)), "dof": int(fit["dof"]),
                    "rms_mm": rms, "converged": bool(fit["result"].success), "nfev": int(fit["result"].nfev),
                    "covariance_log": np.asarray(fit["cov"]).tolist(), "conditions": len(groups),
                    "loads": int(sum(len(r) for _, r in groups))},
            "per_condition": per_cond, "warnings": warnings, "notes": notes}


def _loaded_per_condition(rows, base, P, F, X, groups, fitted: dict, prior: dict) -> list[dict]:
    """Per loaded condition: the measured compliance along the load and the model's before and
    after (the config's scales, the fitted ones) [mm/g]."""
    before, _ = loaded_predictions(base, P, F, groups, prior)
    after, _ = loaded_predictions(base, P, F, groups, fitted)
    out = []
    for ref, rest in groups:
        f = F[rest]
        g = np.linalg.norm(f, axis=1) / 9.81e-3
        u = f / np.linalg.norm(f, axis=1, keepdims=True)

        def slope(T):
            dfl = np.einsum("ij,ij->i", T[rest] - T[ref], u) * 1e3
            return float(np.sum(g * dfl) / np.sum(g * g))

        r = rows.loc[ref]
        out.append({"condition": str(r["condition"]), "direction": str(r["direction"]),
                    "pose_bar": [float(x) for x in P[ref]], "loads_g": [float(x) for x in g],
                    "measured_mm_per_g": slope(X), "model_before_mm_per_g": slope(before),
                    "model_after_mm_per_g": slope(after),
                    "unloaded_miss_before_mm": float(np.linalg.norm(X[ref] - before[ref]) * 1e3),
                    "unloaded_miss_after_mm": float(np.linalg.norm(X[ref] - after[ref]) * 1e3)})
    return out
