"""Plain-scipy reference implementation of the forward statics in docs/model.md.

This module is deliberately written "as a user would write it": the Cosserat
rod ODE is integrated with :func:`scipy.integrate.solve_ivp` and the shooting
problem on the unknown base moment m(0) is solved with
:func:`scipy.optimize.root`.  It has two jobs:

* the timing baseline that ``softcli bench`` prints next to the numba core;
* an independent check of that core.  For this reason it is written from
  docs/model.md (the physics and its conventions) alone and imports
  nothing else from softcli.  No numba.

Conventions (docs/model.md, Rucker & Webster): base frame with +z from the base to
the tip (the robot hangs, gravity (0, 0, +9.81)); n(s), m(s) are the internal
force and moment in the base frame; the 18-entry state is
``[p (3), R (9, row-major), n (3), m (3)]``.  Pressures are given in bar and
converted to Pa (1 bar = 1e5 Pa) internally.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares, root

BAR_TO_PA = 1.0e5

__all__ = ["default_params", "baseline_forward", "baseline_ik"]


# --------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------
def default_params() -> dict:
    """docs/model.md defaults in SI units (E-law coefficients in kPa / bar)."""
    d = 8.25e-3
    chambers = []
    chamber_group = []
    for g, group_deg in enumerate((0.0, 120.0, 240.0)):
        for off_deg in (-40.0, 0.0, 40.0):
            th = math.radians(group_deg + off_deg)
            chambers.append((d * math.cos(th), d * math.sin(th)))
            chamber_group.append(g)
    return {
        "length_m": 0.115,
        "outer_radius_m": 11.5e-3,
        "lumen_radius_m": 5.0e-3,
        "density_kg_m3": 1070.0,
        "poisson_ratio": 0.5,
        "gravity_m_s2": (0.0, 0.0, 9.81),
        "pressure_max_bar": 2.0,
        "chamber_radius_m": 2.25e-3,
        "chambers": chambers,
        "chamber_group": chamber_group,
        "a_kpa": 216.83,
        "b_kpa": 44.13,
        "c": 1.414,
        "d_per_bar": 1.113,
        "delta_kpa": 0.0,
    }


def _merge(params):
    p = default_params()
    if params:
        p.update(params)
    return p


def _section(params):
    """Area, second moments and torsion constant of the solid silicone."""
    R = float(params["outer_radius_m"])
    rl = float(params["lumen_radius_m"])
    rc = float(params["chamber_radius_m"])
    ch = np.asarray(params["chambers"], dtype=float).reshape(-1, 2)
    A = math.pi * (R**2 - rl**2) - len(ch) * math.pi * rc**2
    Ac = math.pi * rc**2
    Ixx = math.pi / 4.0 * (R**4 - rl**4) - np.sum(math.pi * rc**4 / 4.0 + Ac * ch[:, 1] ** 2)
    Iyy = math.pi / 4.0 * (R**4 - rl**4) - np.sum(math.pi * rc**4 / 4.0 + Ac * ch[:, 0] ** 2)
    J = Ixx + Iyy
    return A, float(Ixx), float(Iyy), float(J), Ac, ch


def _modulus_pa(params, group_p_bar):
    """E(p) = a + b tanh(c - d p) + delta [kPa], p = max group pressure [bar]."""
    p = float(np.max(group_p_bar)) if len(group_p_bar) else 0.0
    e_kpa = (params["a_kpa"] + params["b_kpa"] * math.tanh(params["c"] - params["d_per_bar"] * p)
             + params["delta_kpa"])
    return 1.0e3 * e_kpa


# --------------------------------------------------------------------------
# forward statics
# --------------------------------------------------------------------------
def _setup(pressures_bar, params):
    pr = np.asarray(pressures_bar, dtype=float).ravel()
    groups = np.asarray(params["chamber_group"], dtype=int)
    if pr.size <= groups.max():
        raise ValueError(f"need {groups.max() + 1} group pressures, got {pr.size}")
    A, Ixx, Iyy, J, Ac, ch = _section(params)
    E = _modulus_pa(params, pr)
    G = E / (2.0 * (1.0 + params["poisson_ratio"]))
    P = pr[groups] * BAR_TO_PA  # Pa per chamber
    # fluid wrench carried by the chambers (body frame)
    f_P = np.array([0.0, 0.0, np.sum(P) * Ac])
    # r_k x e3 = (y_k, -x_k, 0)
    l_P = np.array([np.sum(P * ch[:, 1]) * Ac, -np.sum(P * ch[:, 0]) * Ac, 0.0])
    Kse_inv = 1.0 / np.array([G * A, G * A, E * A])
    Kbt_inv = 1.0 / np.array([E * Ixx, E * Iyy, G * J])
    f_ext = params["density_kg_m3"] * A * np.asarray(params["gravity_m_s2"], dtype=float)
    return dict(f_P=f_P, l_P=l_P, Kse_inv=Kse_inv, Kbt_inv=Kbt_inv, f_ext=f_ext,
                L=float(params["length_m"]))


def _make_rhs(c):
    f_P, l_P = c["f_P"], c["l_P"]
    Kse_inv, Kbt_inv, f_ext = c["Kse_inv"], c["Kbt_inv"], c["f_ext"]
    e3 = np.array([0.0, 0.0, 1.0])
    mf = -f_ext

    def rhs(s, y):
        R = y[3:12].reshape(3, 3)
        n = y[12:15]
        m = y[15:18]
        v = e3 + Kse_inv * (R.T @ n + f_P)
        u = Kbt_inv * (R.T @ m + l_P)
        uhat = np.array([[0.0, -u[2], u[1]],
                         [u[2], 0.0, -u[0]],
                         [-u[1], u[0], 0.0]])
        dp = R @ v
        dR = R @ uhat
        dm = -np.cross(dp, n)
        out = np.empty(18)
        out[0:3] = dp
        out[3:12] = dR.ravel()
        out[12:15] = mf
        out[15:18] = dm
        return out

    return rhs


def _integrate(rhs, n0, m0, L, rtol, atol):
    y0 = np.zeros(18)
    y0[3:12] = np.eye(3).ravel()
    y0[12:15] = n0
    y0[15:18] = m0
    sol = solve_ivp(rhs, (0.0, L), y0, rtol=rtol, atol=atol)
    return sol.y[:, -1], sol.success


def baseline_forward(pressures_bar, params=None, tip_force=(0, 0, 0), tip_moment=(0, 0, 0),
                     m0_guess=None, rtol=1e-8, atol=1e-10) -> dict:
    """Forward statics by shooting on m(0) with solve_ivp + root.

    Returns ``tip`` [m], ``R`` (tip orientation), ``m0`` (base moment, N m),
    ``converged``, ``residual`` (|m(L) - M_tip| in N m) and
    ``bending_angle_deg`` (angle between R(L) e3 and +z).
    """
    params = _merge(params)
    c = _setup(pressures_bar, params)
    L = c["L"]
    F_tip = np.asarray(tip_force, dtype=float).reshape(3)
    M_tip = np.asarray(tip_moment, dtype=float).reshape(3)
    # n' = -f_ext is state independent -> n(0) is known exactly
    n0 = F_tip + c["f_ext"] * L
    rhs = _make_rhs(c)

    def residual(m0):
        yL, _ = _integrate(rhs, n0, m0, L, rtol, atol)
        return yL[15:18] - M_tip

    # Moment scale: the larger of the self-weight moment and the tip load.  Convergence is
    # judged on the boundary residual itself, not on sol.success: from a guess that is
    # already a root to round-off (e.g. m0 = 0 for equal pressures) hybr reports "not
    # making good progress" although the residual is ~1e-19.  1e-8 of the scale is a tip
    # error of order 1e-9 m for the default robot.
    scale = max(float(np.linalg.norm(n0)) * L, float(np.linalg.norm(M_tip)), 1e-6)
    tol = 1e-8 * scale

    def shoot(x0):
        sol = root(residual, x0, method="hybr")
        yL, ok = _integrate(rhs, n0, sol.x, L, rtol, atol)
        res = float(np.linalg.norm(yL[15:18] - M_tip))
        return sol.x, yL, res, bool(ok and res <= tol)

    x0 = np.zeros(3) if m0_guess is None else np.asarray(m0_guess, dtype=float).reshape(3)
    # MINPACK's hybr bounds its first step by factor * |x0| (scaled) unless x0 == 0, so a
    # tiny non-zero guess (warm start from an axisymmetric state) freezes it: snap to zero.
    if np.linalg.norm(x0) < 1e-6 * scale:
        x0 = np.zeros(3)
    m0, yL, res, conv = shoot(x0)
    if not conv and np.any(x0 != 0.0):  # a bad warm start: retry cold
        m0, yL, res, conv = shoot(np.zeros(3))
    R_L = yL[3:12].reshape(3, 3).copy()
    cos_b = float(np.clip(R_L[2, 2], -1.0, 1.0))
    return {
        "tip": yL[0:3].copy(),
        "R": R_L,
        "m0": np.asarray(m0, dtype=float).copy(),
        "converged": conv,
        "residual": res,
        "bending_angle_deg": math.degrees(math.acos(cos_b)),
    }


# --------------------------------------------------------------------------
# inverse kinematics
# --------------------------------------------------------------------------
def baseline_ik(target_m, params=None, p_guess_bar=None) -> dict:
    """Pressures reaching ``target_m`` (base frame, m) by least_squares on the
    group pressures within [0, pressure_max_bar], one baseline_forward per
    evaluation (m0 warm-started from the previous evaluation)."""
    params = _merge(params)
    target = np.asarray(target_m, dtype=float).reshape(3)
    n_groups = int(np.max(params["chamber_group"])) + 1
    pmax = float(params["pressure_max_bar"])
    if p_guess_bar is None:
        x0 = np.full(n_groups, 0.1 * pmax)
    else:
        x0 = np.clip(np.asarray(p_guess_bar, dtype=float).reshape(n_groups), 0.0, pmax)

    # dogbox rather than trf: reachable targets often sit on a bound (one group at 0 bar),
    # which trf only approaches asymptotically (5e-7 m left at (0.5, 0.2, 0) vs 1e-15).
    warm = {"m0": None}

    def fun(pb):
        out = baseline_forward(pb, params, m0_guess=warm["m0"])
        if out["converged"]:
            warm["m0"] = out["m0"]
        return out["tip"] - target

    sol = least_squares(fun, x0, bounds=(np.zeros(n_groups), np.full(n_groups, pmax)),
                        method="dogbox", x_scale=0.1, diff_step=1e-6, xtol=1e-12, ftol=1e-12,
                        gtol=1e-12)
    final = baseline_forward(sol.x, params, m0_guess=warm["m0"])
    err = float(np.linalg.norm(final["tip"] - target))
    return {
        "pressures_bar": np.asarray(sol.x, dtype=float),
        "tip": final["tip"],
        "error_m": err,
        "converged": bool(final["converged"] and err < 1e-5),
    }
