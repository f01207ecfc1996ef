"""Numba kernels of the Cosserat-rod statics of docs/model.md, on bare SI floats and arrays.

Everything compiled lives in this one file on purpose: numba's on-disk cache is keyed on the
source file of each function, so a kernel that inlines a helper from another file would keep a
stale copy of it after an update. No classes, no I/O, no imports from the rest of softcli but the
slot names of softcli.core.layout (plain integers, compiled in as constants; `_WRITTEN_FOR` below
ties this file to the layout it was compiled against).

State along the rod (15 floats): p (0:3), R row-major (3:12), m (12:15), all in the base frame.
n(s) is not integrated: with gravity as the only distributed load n(s) = n0 - w s exactly
(docs/model.md, "Statics"), w = rho A g, n0 = F_tip + w L.

Packed parameters (built by softcli.model from a validated config):
  geo   (GEO_SIZE,)  L, kse_hat(3), kbt_hat(3), w(3)  K_se = E*kse_hat, K_bt = E*kbt_hat, w = rho A g
  gfz   = (G,)   axial fluid force per Pa of each group   = A_c * n_chambers
  gl    = (G,3)  fluid moment per Pa of each group        = sum_k A_c (r_k x e3)
  elaw  (ELAW_SIZE,) kind (tanh, constant), a, b, c, d, delta, constant, pmode (max, mean)  (kPa, bar)
geo and elaw are read only through the names of softcli.core.layout, which documents every slot.
Tangent directions ("seeds", nd of them) carry the forward-mode derivative of the discrete RK4
map, so Jacobians and the compliance are exact for the discretised problem, not approximations.
"""
import numpy as np
from numba import njit, prange

__all__ = ["modulus", "integrate", "integrate0", "integrate_tan", "warm_size", "remember_ik", "solve_small", "fluid_loads", "base_force", "moment_scale", "forward",
           "compliance", "centreline", "forward_batch", "inverse"]

from .layout import (ELAW_A, ELAW_B, ELAW_C, ELAW_CONSTANT, ELAW_D, ELAW_DELTA, ELAW_KIND, ELAW_PMODE,
                     GEO_KBT, GEO_KSE, GEO_L, GEO_W, LAW_CONSTANT, PMODE_MAX, signature as _layout_signature)

# numba compiles the names above into the kernels as constants, and keys its on-disk cache on this
# file alone: the layout these kernels were written and cached for. A change of softcli/core/layout.py
# stops the import here until this line is updated to match, an edit of this file that also
# invalidates the stale cache.
_WRITTEN_FOR = ("GEO_L=0 GEO_KSE=1 GEO_KSE_AXIAL=3 GEO_KBT=4 GEO_W=7 GEO_SIZE=10 ELAW_KIND=0 ELAW_A=1 ELAW_B=2 "
                "ELAW_C=3 ELAW_D=4 ELAW_DELTA=5 ELAW_CONSTANT=6 ELAW_PMODE=7 ELAW_SIZE=8 LAW_TANH=0.0 "
                "LAW_CONSTANT=1.0 PMODE_MAX=0.0 PMODE_MEAN=1.0")
if _layout_signature() != _WRITTEN_FOR:  # pragma: no cover - a developer's edit of layout.py
    raise ImportError("softcli/core/layout.py changed: check every kernel against the new layout, then set "
                      f"_WRITTEN_FOR in softcli/core/kernels.py to {_layout_signature()!r}")


@njit(cache=True)
def modulus(P, elaw, dEdP):
    """E [Pa] of docs/model.md's E(p) at group pressures P [Pa]; fills dE/dP_g [Pa/Pa]."""
    G = P.shape[0]
    for g in range(G):
        dEdP[g] = 0.0
    if G == 0:
        pbar = 0.0
    elif elaw[ELAW_PMODE] == PMODE_MAX:
        imax = 0
        for g in range(1, G):
            if P[g] > P[imax]:
                imax = g
        pbar = P[imax] * 1e-5
    else:
        s = 0.0
        for g in range(G):
            s += P[g]
        pbar = s / G * 1e-5
    if elaw[ELAW_KIND] == LAW_CONSTANT:
        return (elaw[ELAW_CONSTANT] + elaw[ELAW_DELTA]) * 1e3
    t = np.tanh(elaw[ELAW_C] - elaw[ELAW_D] * pbar)
    E = (elaw[ELAW_A] + elaw[ELAW_B] * t + elaw[ELAW_DELTA]) * 1e3
    dE = -elaw[ELAW_B] * (1.0 - t * t) * elaw[ELAW_D] * 1e3 * 1e-5  # dE/dp in Pa per Pa
    if G > 0:
        if elaw[ELAW_PMODE] == PMODE_MAX:
            dEdP[imax] = dE
        else:
            for g in range(G):
                dEdP[g] = dE / G
    return E


@njit(cache=True)
def _strains(y, n, fz, lP, inv, v, u):
    """v, u of the constitutive law (body frame) at state y under internal force n.

    inv = [1/(E kse_j), 1/(E kbt_j)]: reciprocals taken once per integration (divisions cost
    more than the rest of the right-hand side)."""
    for j in range(3):
        nb = y[3 + j] * n[0] + y[6 + j] * n[1] + y[9 + j] * n[2]
        mb = y[3 + j] * y[12] + y[6 + j] * y[13] + y[9 + j] * y[14]
        fb = fz if j == 2 else 0.0
        v[j] = (nb + fb) * inv[j]
        u[j] = (mb + lP[j]) * inv[3 + j]
    v[2] += 1.0


@njit(cache=True)
def _deriv(y, n, v, u, k, st):
    """y' of docs/model.md's ODE, into k[st], given the strains: p' = R v, R' = R u^, m' = -p' x n."""
    for i in range(3):
        r0 = y[3 + 3 * i]
        r1 = y[4 + 3 * i]
        r2 = y[5 + 3 * i]
        k[st, i] = r0 * v[0] + r1 * v[1] + r2 * v[2]
        k[st, 3 + 3 * i] = r1 * u[2] - r2 * u[1]
        k[st, 4 + 3 * i] = r2 * u[0] - r0 * u[2]
        k[st, 5 + 3 * i] = r0 * u[1] - r1 * u[0]
    k[st, 12] = -(k[st, 1] * n[2] - k[st, 2] * n[1])
    k[st, 13] = -(k[st, 2] * n[0] - k[st, 0] * n[2])
    k[st, 14] = -(k[st, 0] * n[1] - k[st, 1] * n[0])


@njit(cache=True)
def _deriv_tan(y, n, inv, v, u, k, st, Ts, d, dn, dEr, dfz, dlP, kt, dv, du):
    """Directional derivative of y' (= k[st]) along tangent Ts[d] with seeds dn[d], dE[d], ...

    dEr[d] = dE[d] / E. Result in kt[st, d]. Indices instead of slices and caller-owned scratch dv, du: no
    allocation or view in the innermost loop (this is where the time goes).
    """
    for j in range(3):
        dnb = (Ts[d, 3 + j] * n[0] + Ts[d, 6 + j] * n[1] + Ts[d, 9 + j] * n[2]
               + y[3 + j] * dn[d, 0] + y[6 + j] * dn[d, 1] + y[9 + j] * dn[d, 2])
        dmb = (Ts[d, 3 + j] * y[12] + Ts[d, 6 + j] * y[13] + Ts[d, 9 + j] * y[14]
               + y[3 + j] * Ts[d, 12] + y[6 + j] * Ts[d, 13] + y[9 + j] * Ts[d, 14])
        dfb = dfz[d] if j == 2 else 0.0
        ve = v[j] - 1.0 if j == 2 else v[j]
        dv[j] = (dnb + dfb) * inv[j] - ve * dEr[d]
        du[j] = (dmb + dlP[d, j]) * inv[3 + j] - u[j] * dEr[d]
    for i in range(3):
        r0 = y[3 + 3 * i]
        r1 = y[4 + 3 * i]
        r2 = y[5 + 3 * i]
        t0 = Ts[d, 3 + 3 * i]
        t1 = Ts[d, 4 + 3 * i]
        t2 = Ts[d, 5 + 3 * i]
        kt[st, d, i] = t0 * v[0] + t1 * v[1] + t2 * v[2] + r0 * dv[0] + r1 * dv[1] + r2 * dv[2]
        kt[st, d, 3 + 3 * i] = t1 * u[2] - t2 * u[1] + r1 * du[2] - r2 * du[1]
        kt[st, d, 4 + 3 * i] = t2 * u[0] - t0 * u[2] + r2 * du[0] - r0 * du[2]
        kt[st, d, 5 + 3 * i] = t0 * u[1] - t1 * u[0] + r0 * du[1] - r1 * du[0]
    # m' = -p' x n  ->  dm' = -(dp' x n + p' x dn), p' = k[st, 0:3]
    a0 = kt[st, d, 0]
    a1 = kt[st, d, 1]
    a2 = kt[st, d, 2]
    kt[st, d, 12] = -(a1 * n[2] - a2 * n[1] + k[st, 1] * dn[d, 2] - k[st, 2] * dn[d, 1])
    kt[st, d, 13] = -(a2 * n[0] - a0 * n[2] + k[st, 2] * dn[d, 0] - k[st, 0] * dn[d, 2])
    kt[st, d, 14] = -(a0 * n[1] - a1 * n[0] + k[st, 0] * dn[d, 1] - k[st, 1] * dn[d, 0])


@njit(cache=True)
def integrate(m0, n0, E, fz, lP, geo, N, T, dn, dE, dfz, dlP, yL, store, Fn):
    """Fixed-step RK4 from s=0 to L; returns tip state in yL.

    T (nd,15) holds the tangent seeds at s=0 on entry and their values at s=L on exit; dn, dE,
    dfz, dlP (per direction) are the seeds of n0, E and the fluid loads. store, if it has N+1
    rows, receives the state at every node (for centreline plots and the integral compliance).
    Fn, if it has N+1 rows, holds point forces [N] at the nodes (contact, base frame): n jumps by
    -Fn[k] past node k, so n0 must include their sum (see base_force).
    Cost: 4N evaluations of the ODE plus 4N of each tangent.
    """
    nd = T.shape[0]
    L = geo[GEO_L]
    h = L / N
    y = np.zeros(15)
    y[3] = 1.0
    y[7] = 1.0
    y[11] = 1.0
    y[12] = m0[0]
    y[13] = m0[1]
    y[14] = m0[2]
    ys = np.empty(15)
    k = np.empty((4, 15))
    Ts = np.empty((nd, 15))
    kt = np.empty((4, nd, 15))
    n = np.empty(3)
    v = np.empty(3)
    u = np.empty(3)
    dv = np.empty(3)
    du = np.empty(3)
    do_store = store.shape[0] == N + 1
    has_Fn = Fn.shape[0] == N + 1
    cum = np.zeros(3)
    inv = np.empty(6)
    for j in range(3):
        inv[j] = 1.0 / (E * geo[GEO_KSE + j])
        inv[3 + j] = 1.0 / (E * geo[GEO_KBT + j])
    dEr = np.empty(nd)
    for d in range(nd):
        dEr[d] = dE[d] / E
    if do_store:
        store[0, :] = y
    for i in range(N):
        s0 = i * h
        if has_Fn:
            for j in range(3):
                cum[j] += Fn[i, j]
        for st in range(4):
            if st == 0:
                c = 0.0
                sc = s0
            elif st == 3:
                c = h
                sc = s0 + h
            else:
                c = 0.5 * h
                sc = s0 + 0.5 * h
            for j in range(3):
                n[j] = n0[j] - geo[GEO_W + j] * sc - cum[j]
            if st == 0:
                for q in range(15):
                    ys[q] = y[q]
                for d in range(nd):
                    for q in range(15):
                        Ts[d, q] = T[d, q]
            else:
                for q in range(15):
                    ys[q] = y[q] + c * k[st - 1, q]
                for d in range(nd):
                    for q in range(15):
                        Ts[d, q] = T[d, q] + c * kt[st - 1, d, q]
            _strains(ys, n, fz, lP, inv, v, u)
            _deriv(ys, n, v, u, k, st)
            for d in range(nd):
                _deriv_tan(ys, n, inv, v, u, k, st, Ts, d, dn, dEr, dfz, dlP, kt, dv, du)
        for q in range(15):
            y[q] += h / 6.0 * (k[0, q] + 2.0 * k[1, q] + 2.0 * k[2, q] + k[3, q])
        for d in range(nd):
            for q in range(15):
                T[d, q] += h / 6.0 * (kt[0, d, q] + 2.0 * kt[1, d, q] + 2.0 * kt[2, d, q] + kt[3, d, q])
        if do_store:
            store[i + 1, :] = y
    for q in range(15):
        yL[q] = y[q]


@njit(cache=True)
def _rhs0(y0, y1, y2, y3, y4, y5, y6, y7, y8, y9, y10, y11, y12, y13, y14, n0, n1, n2, fz, l0, l1, l2,
          a0, a1, a2, b0, b1, b2):
    """y' of docs/model.md's ODE on scalars (a_j = 1/(E kse_j), b_j = 1/(E kbt_j)): no arrays, so the
    tangent-free integration stays in registers. Same law as _strains + _deriv."""
    v0 = (y3 * n0 + y6 * n1 + y9 * n2) * a0
    v1 = (y4 * n0 + y7 * n1 + y10 * n2) * a1
    v2 = (y5 * n0 + y8 * n1 + y11 * n2 + fz) * a2 + 1.0
    u0 = (y3 * y12 + y6 * y13 + y9 * y14 + l0) * b0
    u1 = (y4 * y12 + y7 * y13 + y10 * y14 + l1) * b1
    u2 = (y5 * y12 + y8 * y13 + y11 * y14 + l2) * b2
    p0 = y3 * v0 + y4 * v1 + y5 * v2
    p1 = y6 * v0 + y7 * v1 + y8 * v2
    p2 = y9 * v0 + y10 * v1 + y11 * v2
    return (p0, p1, p2,
            y4 * u2 - y5 * u1, y5 * u0 - y3 * u2, y3 * u1 - y4 * u0,
            y7 * u2 - y8 * u1, y8 * u0 - y6 * u2, y6 * u1 - y7 * u0,
            y10 * u2 - y11 * u1, y11 * u0 - y9 * u2, y9 * u1 - y10 * u0,
            -(p1 * n2 - p2 * n1), -(p2 * n0 - p0 * n2), -(p0 * n1 - p1 * n0))


@njit(cache=True)
def _compliances(E, geo):
    """a_j = 1/(E kse_j) and b_j = 1/(E kbt_j): the shear/extension and bending-torsion
    compliances per unit length of docs/model.md's constitutive law, as the scalar integrators use them."""
    return (1.0 / (E * geo[GEO_KSE]), 1.0 / (E * geo[GEO_KSE + 1]), 1.0 / (E * geo[GEO_KSE + 2]),
            1.0 / (E * geo[GEO_KBT]), 1.0 / (E * geo[GEO_KBT + 1]), 1.0 / (E * geo[GEO_KBT + 2]))


@njit(cache=True)
def _step_loads(n0, w0, w1, w2, c0, c1, c2, s0, h):
    """n(s) = n0 - w s - (node forces passed, c) at the start, middle and end of the RK4 step
    [s0, s0 + h], as 3-tuples."""
    sm = s0 + 0.5 * h
    se = s0 + h
    return ((n0[0] - w0 * s0 - c0, n0[1] - w1 * s0 - c1, n0[2] - w2 * s0 - c2),
            (n0[0] - w0 * sm - c0, n0[1] - w1 * sm - c1, n0[2] - w2 * sm - c2),
            (n0[0] - w0 * se - c0, n0[1] - w1 * se - c1, n0[2] - w2 * se - c2))


@njit(cache=True)
def _axpy15(y, c, k):
    """y + c k on 15-tuples."""
    return (y[0] + c * k[0], y[1] + c * k[1], y[2] + c * k[2], y[3] + c * k[3], y[4] + c * k[4],
            y[5] + c * k[5], y[6] + c * k[6], y[7] + c * k[7], y[8] + c * k[8], y[9] + c * k[9],
            y[10] + c * k[10], y[11] + c * k[11], y[12] + c * k[12], y[13] + c * k[13], y[14] + c * k[14])


@njit(cache=True)
def _rk15(y, q, k1, k2, k3, k4):
    """y + q (k1 + 2 k2 + 2 k3 + k4) on 15-tuples: the RK4 update."""
    return (y[0] + q * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            y[1] + q * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            y[2] + q * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            y[3] + q * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            y[4] + q * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
            y[5] + q * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
            y[6] + q * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
            y[7] + q * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
            y[8] + q * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
            y[9] + q * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
            y[10] + q * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
            y[11] + q * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11]),
            y[12] + q * (k1[12] + 2.0 * k2[12] + 2.0 * k3[12] + k4[12]),
            y[13] + q * (k1[13] + 2.0 * k2[13] + 2.0 * k3[13] + k4[13]),
            y[14] + q * (k1[14] + 2.0 * k2[14] + 2.0 * k3[14] + k4[14]))


@njit(cache=True)
def integrate0(m0, n0, E, fz, lP, geo, N, yL, Fn):
    """`integrate` without tangents and without storing nodes: the same RK4 map (same result to
    rounding), on scalars and tuples, 3-4x cheaper than integrate with nd = 0. Fn as there."""
    h = geo[GEO_L] / N
    a0, a1, a2, b0, b1, b2 = _compliances(E, geo)
    w0, w1, w2 = geo[GEO_W], geo[GEO_W + 1], geo[GEO_W + 2]
    l0, l1, l2 = lP[0], lP[1], lP[2]
    y = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, m0[0], m0[1], m0[2])
    has_Fn = Fn.shape[0] == N + 1
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    hh = 0.5 * h
    for i in range(N):
        s0 = i * h
        if has_Fn:
            c0 += Fn[i, 0]
            c1 += Fn[i, 1]
            c2 += Fn[i, 2]
        na, nm, nb = _step_loads(n0, w0, w1, w2, c0, c1, c2, s0, h)
        k1 = _rhs0(*y, *na, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2)
        k2 = _rhs0(*_axpy15(y, hh, k1), *nm, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2)
        k3 = _rhs0(*_axpy15(y, hh, k2), *nm, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2)
        k4 = _rhs0(*_axpy15(y, h, k3), *nb, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2)
        y = _rk15(y, h / 6.0, k1, k2, k3, k4)
    for q in range(15):
        yL[q] = y[q]


@njit(cache=True)
def _row15(A, i):
    return (A[i, 0], A[i, 1], A[i, 2], A[i, 3], A[i, 4], A[i, 5], A[i, 6], A[i, 7], A[i, 8], A[i, 9],
            A[i, 10], A[i, 11], A[i, 12], A[i, 13], A[i, 14])


@njit(cache=True)
def _tan_rhs(t, S, ix, dn0, dn1, dn2, dEr, dfz, dl0, dl1, dl2, a0, a1, a2, b0, b1, b2):
    """Directional derivative of y' along tangent t (15-tuple) at stage ix of the stored base pass
    S (rows: y 0:15, v 15:18, u 18:21, n 21:24, p' 24:27). Same law as _deriv_tan, on scalars."""
    y3 = S[ix, 3]
    y4 = S[ix, 4]
    y5 = S[ix, 5]
    y6 = S[ix, 6]
    y7 = S[ix, 7]
    y8 = S[ix, 8]
    y9 = S[ix, 9]
    y10 = S[ix, 10]
    y11 = S[ix, 11]
    y12 = S[ix, 12]
    y13 = S[ix, 13]
    y14 = S[ix, 14]
    v0 = S[ix, 15]
    v1 = S[ix, 16]
    v2 = S[ix, 17]
    u0 = S[ix, 18]
    u1 = S[ix, 19]
    u2 = S[ix, 20]
    n0 = S[ix, 21]
    n1 = S[ix, 22]
    n2 = S[ix, 23]
    q0 = S[ix, 24]
    q1 = S[ix, 25]
    q2 = S[ix, 26]
    dv0 = (t[3] * n0 + t[6] * n1 + t[9] * n2 + y3 * dn0 + y6 * dn1 + y9 * dn2) * a0 - v0 * dEr
    dv1 = (t[4] * n0 + t[7] * n1 + t[10] * n2 + y4 * dn0 + y7 * dn1 + y10 * dn2) * a1 - v1 * dEr
    dv2 = (t[5] * n0 + t[8] * n1 + t[11] * n2 + y5 * dn0 + y8 * dn1 + y11 * dn2 + dfz) * a2 - (v2 - 1.0) * dEr
    du0 = (t[3] * y12 + t[6] * y13 + t[9] * y14 + y3 * t[12] + y6 * t[13] + y9 * t[14] + dl0) * b0 - u0 * dEr
    du1 = (t[4] * y12 + t[7] * y13 + t[10] * y14 + y4 * t[12] + y7 * t[13] + y10 * t[14] + dl1) * b1 - u1 * dEr
    du2 = (t[5] * y12 + t[8] * y13 + t[11] * y14 + y5 * t[12] + y8 * t[13] + y11 * t[14] + dl2) * b2 - u2 * dEr
    p0 = t[3] * v0 + t[4] * v1 + t[5] * v2 + y3 * dv0 + y4 * dv1 + y5 * dv2
    p1 = t[6] * v0 + t[7] * v1 + t[8] * v2 + y6 * dv0 + y7 * dv1 + y8 * dv2
    p2 = t[9] * v0 + t[10] * v1 + t[11] * v2 + y9 * dv0 + y10 * dv1 + y11 * dv2
    return (p0, p1, p2,
            t[4] * u2 - t[5] * u1 + y4 * du2 - y5 * du1,
            t[5] * u0 - t[3] * u2 + y5 * du0 - y3 * du2,
            t[3] * u1 - t[4] * u0 + y3 * du1 - y4 * du0,
            t[7] * u2 - t[8] * u1 + y7 * du2 - y8 * du1,
            t[8] * u0 - t[6] * u2 + y8 * du0 - y6 * du2,
            t[6] * u1 - t[7] * u0 + y6 * du1 - y7 * du0,
            t[10] * u2 - t[11] * u1 + y10 * du2 - y11 * du1,
            t[11] * u0 - t[9] * u2 + y11 * du0 - y9 * du2,
            t[9] * u1 - t[10] * u0 + y9 * du1 - y10 * du0,
            -(p1 * n2 - p2 * n1 + q1 * dn2 - q2 * dn1),
            -(p2 * n0 - p0 * n2 + q2 * dn0 - q0 * dn2),
            -(p0 * n1 - p1 * n0 + q0 * dn1 - q1 * dn0))


@njit(cache=True)
def _store_stage(S, ix, y, na, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2, k):
    """Row ix of the base pass: stage state y, strains v, u, internal force na, p' = k[0:3]."""
    for q in range(15):
        S[ix, q] = y[q]
    S[ix, 15] = (y[3] * na[0] + y[6] * na[1] + y[9] * na[2]) * a0
    S[ix, 16] = (y[4] * na[0] + y[7] * na[1] + y[10] * na[2]) * a1
    S[ix, 17] = (y[5] * na[0] + y[8] * na[1] + y[11] * na[2] + fz) * a2 + 1.0
    S[ix, 18] = (y[3] * y[12] + y[6] * y[13] + y[9] * y[14] + l0) * b0
    S[ix, 19] = (y[4] * y[12] + y[7] * y[13] + y[10] * y[14] + l1) * b1
    S[ix, 20] = (y[5] * y[12] + y[8] * y[13] + y[11] * y[14] + l2) * b2
    S[ix, 21] = na[0]
    S[ix, 22] = na[1]
    S[ix, 23] = na[2]
    S[ix, 24] = k[0]
    S[ix, 25] = k[1]
    S[ix, 26] = k[2]


@njit(cache=True)
def integrate_tan(m0, n0, E, fz, lP, geo, N, T, dn, dE, dfz, dlP, yL, Fn):
    """`integrate` with tangents but without storing nodes, restructured for speed: one base pass
    (tuples, its 4N stage states stored), then each tangent direction along it on scalars.
    The same discrete RK4 map and its exact forward-mode derivative (equal to rounding).
    """
    nd = T.shape[0]
    h = geo[GEO_L] / N
    a0, a1, a2, b0, b1, b2 = _compliances(E, geo)
    w0, w1, w2 = geo[GEO_W], geo[GEO_W + 1], geo[GEO_W + 2]
    l0, l1, l2 = lP[0], lP[1], lP[2]
    S = np.empty((4 * N, 27))
    y = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, m0[0], m0[1], m0[2])
    has_Fn = Fn.shape[0] == N + 1
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    hh = 0.5 * h
    for i in range(N):
        s0 = i * h
        if has_Fn:
            c0 += Fn[i, 0]
            c1 += Fn[i, 1]
            c2 += Fn[i, 2]
        na, nm, nb = _step_loads(n0, w0, w1, w2, c0, c1, c2, s0, h)
        k1 = _rhs0(*y, *na, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2)
        _store_stage(S, 4 * i, y, na, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2, k1)
        y2 = _axpy15(y, hh, k1)
        k2 = _rhs0(*y2, *nm, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2)
        _store_stage(S, 4 * i + 1, y2, nm, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2, k2)
        y3 = _axpy15(y, hh, k2)
        k3 = _rhs0(*y3, *nm, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2)
        _store_stage(S, 4 * i + 2, y3, nm, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2, k3)
        y4 = _axpy15(y, h, k3)
        k4 = _rhs0(*y4, *nb, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2)
        _store_stage(S, 4 * i + 3, y4, nb, fz, l0, l1, l2, a0, a1, a2, b0, b1, b2, k4)
        y = _rk15(y, h / 6.0, k1, k2, k3, k4)
    for q in range(15):
        yL[q] = y[q]
    for d in range(nd):
        t = _row15(T, d)
        dEr = dE[d] / E
        dn0 = dn[d, 0]
        dn1 = dn[d, 1]
        dn2 = dn[d, 2]
        dfd = dfz[d]
        dl0 = dlP[d, 0]
        dl1 = dlP[d, 1]
        dl2 = dlP[d, 2]
        for i in range(N):
            j1 = _tan_rhs(t, S, 4 * i, dn0, dn1, dn2, dEr, dfd, dl0, dl1, dl2, a0, a1, a2, b0, b1, b2)
            j2 = _tan_rhs(_axpy15(t, hh, j1), S, 4 * i + 1, dn0, dn1, dn2, dEr, dfd, dl0, dl1, dl2,
                          a0, a1, a2, b0, b1, b2)
            j3 = _tan_rhs(_axpy15(t, hh, j2), S, 4 * i + 2, dn0, dn1, dn2, dEr, dfd, dl0, dl1, dl2,
                          a0, a1, a2, b0, b1, b2)
            j4 = _tan_rhs(_axpy15(t, h, j3), S, 4 * i + 3, dn0, dn1, dn2, dEr, dfd, dl0, dl1, dl2,
                          a0, a1, a2, b0, b1, b2)
            t = _rk15(t, h / 6.0, j1, j2, j3, j4)
        for q in range(15):
            T[d, q] = t[q]


@njit(cache=True)
def solve_small(A, b, x):
    """x = A^-1 b by Gaussian elimination with partial pivoting (n <= ~10); False if singular."""
    n = b.shape[0]
    M = A.copy()
    r = b.copy()
    for c in range(n):
        piv = c
        for i in range(c + 1, n):
            if abs(M[i, c]) > abs(M[piv, c]):
                piv = i
        if not (abs(M[piv, c]) > 1e-300):
            return False
        if piv != c:
            for j in range(n):
                tmp = M[c, j]
                M[c, j] = M[piv, j]
                M[piv, j] = tmp
            tmp = r[c]
            r[c] = r[piv]
            r[piv] = tmp
        for i in range(c + 1, n):
            f = M[i, c] / M[c, c]
            for j in range(c, n):
                M[i, j] -= f * M[c, j]
            r[i] -= f * r[c]
    for i in range(n - 1, -1, -1):
        s = r[i]
        for j in range(i + 1, n):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]
    for i in range(n):
        if not np.isfinite(x[i]):
            return False
    return True


@njit(cache=True)
def fluid_loads(P, gfz, gl, lP):
    """Axial fluid force f_P,z [N] and fluid moment l_P [N m] (body frame) of group pressures P [Pa]."""
    fz = 0.0
    lP[0] = 0.0
    lP[1] = 0.0
    lP[2] = 0.0
    for g in range(P.shape[0]):
        fz += P[g] * gfz[g]
        for j in range(3):
            lP[j] += P[g] * gl[g, j]
    return fz


@njit(cache=True)
def base_force(F, Fn, geo, n0):
    """n(0) = F_tip + w L + sum of nodal point forces (docs/model.md: exact, no shooting needed)."""
    for j in range(3):
        n0[j] = F[j] + geo[GEO_W + j] * geo[GEO_L]
        for k in range(Fn.shape[0]):
            n0[j] += Fn[k, j]


@njit(cache=True)
def _loads(P, F, Fn, geo, gfz, gl, elaw, dEdP, lP, n0):
    """What the pressures and loads of one solve fix before any integration: E, dE/dP, the fluid
    force and moment, n(0). Returns (E, fz); fills dEdP, lP and n0."""
    E = modulus(P, elaw, dEdP)
    fz = fluid_loads(P, gfz, gl, lP)
    base_force(F, Fn, geo, n0)
    return E, fz


@njit(cache=True)
def moment_scale(geo, E):
    """Moment [N m] that bends the rod by ~1 rad over its length: the residual's unit."""
    kb = min(geo[GEO_KBT], geo[GEO_KBT + 1])
    return E * kb / geo[GEO_L]


@njit(cache=True)
def _residual(r, scale, y):
    """max |r_i| / scale, or inf when r or the tip state y holds a NaN or an inf.

    (max() silently drops NaNs: a diverged integration must never look converged.)
    """
    out = 0.0
    for i in range(3):
        a = abs(r[i])
        if not np.isfinite(a):
            return np.inf
        out = max(out, a)
    for q in range(y.shape[0]):
        if not np.isfinite(y[q]):
            return np.inf
    return out / scale


@njit(cache=True)
def _tip_rotation_tangent(yL, T, d, out):
    """delta theta (base frame) = vee(dR R^T) of tangent direction d, skew part only."""
    X = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += T[d, 3 + 3 * i + k] * yL[3 + 3 * j + k]
            X[i, j] = s
    out[0] = 0.5 * (X[2, 1] - X[1, 2])
    out[1] = 0.5 * (X[0, 2] - X[2, 0])
    out[2] = 0.5 * (X[1, 0] - X[0, 1])


@njit(cache=True)
def forward(P, F, M, Fn, m0, ws, geo, gfz, gl, elaw, N, tol, max_iter, want_C, yL, C, info):
    """Shooting solve of docs/model.md's statics for group pressures P [Pa] and tip wrench (F, M).

    m0 (3) is the warm start on entry and the solution on exit. ws (11 + 4G, see warm_size) is
    the warm state of a trajectory, zeros for none: [have_A, have_S, A = dm(L)/dm0 (9), the last
    P (G), S = dm0/dP (3G)]. With have_A the solve starts from m0 + S (P - P_last) (have_S;
    S is a secant estimate of the solution's sensitivity, updated after every solve) and first
    integrates once without tangents: if that already meets tol (the same point again, or a
    good prediction) no tangent integration runs at all; otherwise Broyden steps from the
    stored A, an exact Jacobian only when they stall. Newton from the given start;
    if that fails (a cold start under a large load or pressure), continuation from the unloaded
    straight rod: load and pressures ramped in 4, then 16 stages, each warm-started from the last.
    yL: tip state (15). C (6,6): exact tip compliance when want_C. info = [converged,
    residual (dimensionless, |m(L)-M| / moment_scale), iterations, integrations].
    """
    m_in = m0.copy()
    G = P.shape[0]
    A = ws[2:11].reshape(3, 3)
    Pl = ws[11:11 + G]
    S = ws[11 + G:11 + 4 * G].reshape(3, G)
    warm = ws[0] == 1.0
    if warm and ws[1] == 1.0:
        dpmax = 0.0
        for g in range(G):
            dpmax = max(dpmax, abs(P[g] - Pl[g]))
        if dpmax < 0.2e5:  # a step along a trajectory, not a jump: predict
            for i in range(3):
                a = m0[i]
                for g in range(G):
                    a += S[i, g] * (P[g] - Pl[g])
                m0[i] = a
    ok = _newton(P, F, M, Fn, m0, geo, gfz, gl, elaw, N, tol, max_iter, want_C, yL, C, info, A, warm)
    if not ok and warm:  # a stored Jacobian or a prediction that led astray: Newton afresh
        its0 = info[2]
        nint0 = info[3]
        m0[:] = m_in
        ok = _newton(P, F, M, Fn, m0, geo, gfz, gl, elaw, N, tol, max_iter, want_C, yL, C, info, A, False)
        info[2] += its0
        info[3] += nint0
    if ok:
        _secant_update(P, m_in, m0, ws)
        return True
    ws[0] = 0.0
    ws[1] = 0.0
    its = info[2]
    nint = info[3]
    Ps = np.empty_like(P)
    Fs = np.empty(3)
    Ms = np.empty(3)
    Fns = np.empty_like(Fn)
    for stages in (4, 16):
        m0[:] = 0.0
        for k in range(1, stages + 1):
            f = k / stages
            for g in range(P.shape[0]):
                Ps[g] = f * P[g]
            for j in range(3):
                Fs[j] = f * F[j]
                Ms[j] = f * M[j]
            for q in range(Fn.shape[0]):
                for j in range(3):
                    Fns[q, j] = f * Fn[q, j]
            ok = _newton(Ps, Fs, Ms, Fns, m0, geo, gfz, gl, elaw, N, tol, max_iter,
                         want_C and k == stages, yL, C, info, A, False)
            its += info[2]
            nint += info[3]
            if not ok:
                break
        if ok:
            break
    if not ok:
        m0[:] = m_in
    else:
        ws[0] = 1.0
        for g in range(G):
            Pl[g] = P[g]
    info[2] = its
    info[3] = nint
    return ok


def warm_size(G):
    """Length of forward's warm state ws for G pressure groups (plain Python: calling a kernel,
    even a cached one, costs a cache load at start-up)."""
    return 11 + 4 * G


@njit(cache=True)
def _warm_size(G):
    """warm_size inside the kernels."""
    return 11 + 4 * G


@njit(cache=True)
def _secant_update(P, m_prev, m0, ws):
    """After a converged warm solve: S += (dm - S dP) dP^T / dP^T dP (Broyden on the solution
    map P -> m0, P in bar), the last P := P; have_A set (A was left by _newton)."""
    G = P.shape[0]
    Pl = ws[11:11 + G]
    S = ws[11 + G:11 + 4 * G].reshape(3, G)
    had = ws[0] == 1.0
    ws[0] = 1.0
    if had:
        dd = 0.0
        for g in range(G):
            dd += ((P[g] - Pl[g]) * 1e-5) ** 2
        if dd > 1e-16:
            if ws[1] != 1.0:
                for i in range(3):
                    for g in range(G):
                        S[i, g] = 0.0
            for i in range(3):
                Sd = 0.0
                for g in range(G):
                    Sd += S[i, g] * (P[g] - Pl[g])
                f = (m0[i] - m_prev[i] - Sd) / dd
                for g in range(G):
                    S[i, g] += f * (P[g] - Pl[g]) * 1e-10
            ws[1] = 1.0
    for g in range(G):
        Pl[g] = P[g]


@njit(cache=True)
def _exact_jacobian(m0, n0, E, fz, lP, geo, N, T, dn, dE, dfz, dlP, yL, nostore, Fn, M, r, A, scale):
    """One integration with the three m0 tangents: residual r = m(L) - M, its exact Jacobian A."""
    for d in range(3):
        for q in range(15):
            T[d, q] = 0.0
        T[d, 12 + d] = 1.0
    integrate_tan(m0, n0, E, fz, lP, geo, N, T, dn, dE, dfz, dlP, yL, Fn)
    for i in range(3):
        r[i] = yL[12 + i] - M[i]
        for d in range(3):
            A[i, d] = T[d, 12 + i]
    return _residual(r, scale, yL)


@njit(cache=True)
def _newton(P, F, M, Fn, m0, geo, gfz, gl, elaw, N, tol, max_iter, want_C, yL, C, info, Aw, warmA):
    """Newton on the unknown base
    moment with the exact Jacobian at the start (or, with warmA, the Jacobian Aw of the last
    solve and a first integration without tangents), then Broyden updates (cheap integrations
    without tangents) and a fresh exact Jacobian whenever the residual stops falling fast;
    backtracking keeps every step a descent step, so it never diverges to NaN.
    yL: tip state (15). C (6,6): exact tip compliance when want_C. info = [converged,
    residual (dimensionless, |m(L)-M| / moment_scale), iterations, integrations].
    Long on purpose, as `inverse`: one compiled loop with its scratch arrays allocated once.
    """
    G = P.shape[0]
    dEdP = np.empty(G)
    lP = np.empty(3)
    n0 = np.empty(3)
    E, fz = _loads(P, F, Fn, geo, gfz, gl, elaw, dEdP, lP, n0)
    scale = moment_scale(geo, E)
    nd = 3
    T = np.zeros((nd, 15))
    dn = np.zeros((nd, 3))
    dE = np.zeros(nd)
    dfz = np.zeros(nd)
    dlP = np.zeros((nd, 3))
    nostore = np.zeros((0, 15))
    A = np.empty((3, 3))
    r = np.empty(3)
    rt = np.empty(3)
    dx = np.empty(3)
    mt = np.empty(3)
    yt = np.empty(15)
    nint = 0
    it = 0

    if warmA:
        integrate0(m0, n0, E, fz, lP, geo, N, yL, Fn)
        for i in range(3):
            r[i] = yL[12 + i] - M[i]
            for d in range(3):
                A[i, d] = Aw[i, d]
        res = _residual(r, scale, yL)
        fresh = False
    else:
        res = _exact_jacobian(m0, n0, E, fz, lP, geo, N, T, dn, dE, dfz, dlP, yL, nostore, Fn, M, r, A, scale)
        fresh = True
    nint += 1
    converged = res < tol
    while not converged and it < max_iter:
        it += 1
        ok = solve_small(A, -r, dx)
        if not ok:
            break
        step = 1.0
        accepted = False
        for _ls in range(12):
            for i in range(3):
                mt[i] = m0[i] + step * dx[i]
            integrate0(mt, n0, E, fz, lP, geo, N, yt, Fn)
            nint += 1
            for i in range(3):
                rt[i] = yt[12 + i] - M[i]
            rest = _residual(rt, scale, yt)
            if rest < res:
                accepted = True
                break
            if not fresh:
                break  # a Broyden Jacobian failed: get an exact one before backtracking
            step *= 0.5
        if accepted:
            fast = rest < 0.25 * res
            # Broyden update A += (dr - A s) s^T / s^T s  with s = step*dx
            ss = 0.0
            for i in range(3):
                ss += (step * dx[i]) ** 2
            if ss > 0.0:
                for i in range(3):
                    As = 0.0
                    for d in range(3):
                        As += A[i, d] * step * dx[d]
                    f = (rt[i] - r[i] - As) / ss
                    for d in range(3):
                        A[i, d] += f * step * dx[d]
            for i in range(3):
                m0[i] = mt[i]
                r[i] = rt[i]
            for q in range(15):
                yL[q] = yt[q]
            res = rest
            fresh = False
            converged = res < tol
            if converged or fast:
                continue
        elif fresh:
            break  # no descent along an exact Newton direction: give up, flagged
        # exact Jacobian at the current point
        res = _exact_jacobian(m0, n0, E, fz, lP, geo, N, T, dn, dE, dfz, dlP, yL, nostore, Fn, M, r, A, scale)
        nint += 1
        fresh = True
        converged = res < tol
    if want_C and converged:
        compliance(m0, n0, E, fz, lP, geo, N, yL, C, Fn, A)
        nint += 1
    if converged:
        for i in range(3):
            for d in range(3):
                Aw[i, d] = A[i, d]
    info[0] = 1.0 if converged else 0.0
    info[1] = res
    info[2] = it
    info[3] = nint
    return converged


@njit(cache=True)
def compliance(m0, n0, E, fz, lP, geo, N, yL, C, Fn, A):
    """Exact 6x6 tip compliance (base frame) at the equilibrium with base moment m0.

    A (3x3) receives the exact dm(L)/dm0 there (the next warm solve's Jacobian).

    Six tangents: unit n0 (a tip force) and unit m0. Holding m(L) fixed, a tip force dF moves
    m0 by -A^-1 (dm_L/dn0) dF and a tip moment dM by A^-1 dM (A = dm_L/dm0); the tip twist
    follows from the same tangents. Includes the geometric stiffness of gravity, pressure and
    the present tip load, because it is the derivative of the full nonlinear solution.
    """
    T = np.zeros((6, 15))
    dn = np.zeros((6, 3))
    for j in range(3):
        dn[j, j] = 1.0
        T[3 + j, 12 + j] = 1.0
    z1 = np.zeros(6)
    z3 = np.zeros((6, 3))
    integrate_tan(m0, n0, E, fz, lP, geo, N, T, dn, z1, z1, z3, yL, Fn)
    # columns: twist of each seed, rows 0:3 dp, 3:6 dtheta; rows 6:9 dm_L
    Z = np.empty((9, 6))
    th = np.empty(3)
    for d in range(6):
        for i in range(3):
            Z[i, d] = T[d, i]
            Z[6 + i, d] = T[d, 12 + i]
        _tip_rotation_tangent(yL, T, d, th)
        for i in range(3):
            Z[3 + i, d] = th[i]
    for i in range(3):
        for j in range(3):
            A[i, j] = Z[6 + i, 3 + j]
    col = np.empty(3)
    x = np.empty(3)
    for j in range(6):
        # seed combination that keeps m(L) fixed and applies unit wrench j
        for i in range(3):
            col[i] = -Z[6 + i, j] if j < 3 else (1.0 if i == j - 3 else 0.0)
        solve_small(A, col, x)
        for i in range(6):
            s = Z[i, j] if j < 3 else 0.0
            for k in range(3):
                s += Z[i, 3 + k] * x[k]
            C[i, j] = s


@njit(cache=True)
def centreline(m0, P, F, Fn, geo, gfz, gl, elaw, N, store):
    """Integrate once at a known solution m0 and store all N+1 nodes (for plots)."""
    G = P.shape[0]
    dEdP = np.empty(G)
    lP = np.empty(3)
    n0 = np.empty(3)
    E, fz = _loads(P, F, Fn, geo, gfz, gl, elaw, dEdP, lP, n0)
    yL = np.empty(15)
    z3 = np.zeros((0, 3))
    z1 = np.zeros(0)
    integrate(m0, n0, E, fz, lP, geo, N, np.zeros((0, 15)), z3, z1, z1, z3, yL, store, Fn)
    return E


@njit(parallel=True, cache=True)
def forward_batch(Ps, F, M, Fn, geo, gfz, gl, elaw, N, tol, max_iter, nchunks, order, tips, Rs, m0s, conv):
    """Forward solves of many pressure sets (rows of Ps, Pa) over all cores.

    Rows are solved in the sequence `order` (a permutation of the rows: the caller puts
    neighbouring pressure sets next to each other), split into nchunks contiguous chunks; within
    a chunk each solve warm-starts from the previous one (with its Jacobian and sensitivity), so
    any set costs little more than a warm solve. Failed solves restart cold. Results go to the
    rows' own places.
    """
    B = Ps.shape[0]
    for c in prange(nchunks):
        lo = c * B // nchunks
        hi = (c + 1) * B // nchunks
        m0 = np.zeros(3)
        ws = np.zeros(_warm_size(Ps.shape[1]))
        yL = np.empty(15)
        C = np.empty((6, 6))
        info = np.empty(4)
        for b0 in range(lo, hi):
            b = order[b0]
            ok = forward(Ps[b], F, M, Fn, m0, ws, geo, gfz, gl, elaw, N, tol, max_iter, False, yL, C, info)
            if not ok:
                m0[:] = 0.0
                ws[:] = 0.0
                ok = forward(Ps[b], F, M, Fn, m0, ws, geo, gfz, gl, elaw, N, tol, max_iter, False, yL, C, info)
            for j in range(3):
                tips[b, j] = yL[j]
                m0s[b, j] = m0[j]
            for q in range(9):
                Rs[b, q] = yL[3 + q]
            conv[b] = ok
            if not ok:
                m0[:] = 0.0
                ws[:] = 0.0


@njit(cache=True)
def _box_step(H, g, lam, x, lo, hi, dx):
    """Levenberg-Marquardt step dx minimising g.dx + dx.H.dx/2 + lam*|D dx|^2/2 in lo <= x+dx <= hi.

    Active set on a handful of variables: start with the bounds the gradient pushes against,
    solve on the free ones, clamp the first violations, repeat.
    """
    G = x.shape[0]
    fixed = np.zeros(G, dtype=np.bool_)
    for i in range(G):
        dx[i] = 0.0
        if x[i] <= lo[i] + 1e-14 and g[i] > 0.0:
            fixed[i] = True
        if x[i] >= hi[i] - 1e-14 and g[i] < 0.0:
            fixed[i] = True
    for _pass in range(G + 1):
        idx = np.empty(G, dtype=np.int64)
        nf = 0
        for i in range(G):
            if not fixed[i]:
                idx[nf] = i
                nf += 1
        if nf == 0:
            return
        Hf = np.empty((nf, nf))
        bf = np.empty(nf)
        xf = np.empty(nf)
        hmax = 0.0
        for a in range(nf):
            hmax = max(hmax, H[idx[a], idx[a]])
        for a in range(nf):
            i = idx[a]
            s = g[i]
            for j in range(G):
                if fixed[j]:
                    s += H[i, j] * dx[j]
            bf[a] = -s
            for b in range(nf):
                Hf[a, b] = H[i, idx[b]]
            Hf[a, a] += lam * H[i, i] + 1e-12 * hmax + 1e-300
        if not solve_small(Hf, bf, xf):
            return
        clamped = False
        for a in range(nf):
            i = idx[a]
            dx[i] = xf[a]
            if x[i] + dx[i] < lo[i]:
                dx[i] = lo[i] - x[i]
                fixed[i] = True
                clamped = True
            elif x[i] + dx[i] > hi[i]:
                dx[i] = hi[i] - x[i]
                fixed[i] = True
                clamped = True
        if not clamped:
            return


@njit(cache=True)
def _ik_eval(m0, P, F, M, Fn, off, tp, Sp, tR, wR, geo, gfz, gl, elaw, N, tangents, yL, T, r, J):
    """Residuals of the inverse problem at (m0, P), and with `tangents` their exact Jacobian.

    r[0:3] = m(L) - M (equilibrium), r[3:6] = Sp (q - tp), the error of the tracked point
    q = p(L) + R(L) off (off in the tip frame) in the metric Sp^T Sp (Sp = I: metres), r[6:9] = wR*L*vee(skew(tR^T R))
    (orientation, only when wR > 0). J = dr/d(m0, P), one integration with 3+G tangents; without
    tangents the integration costs a tenth of that. Returns E [Pa].
    """
    G = P.shape[0]
    nd = 3 + G if tangents else 0
    dEdP = np.empty(G)
    lP = np.empty(3)
    n0 = np.empty(3)
    E, fz = _loads(P, F, Fn, geo, gfz, gl, elaw, dEdP, lP, n0)
    dn = np.zeros((nd, 3))
    dE = np.zeros(nd)
    dfz = np.zeros(nd)
    dlP = np.zeros((nd, 3))
    Tn = T[:nd]
    for d in range(nd):
        for q in range(15):
            Tn[d, q] = 0.0
        if d < 3:
            Tn[d, 12 + d] = 1.0
        else:
            dE[d] = dEdP[d - 3]
            dfz[d] = gfz[d - 3]
            for j in range(3):
                dlP[d, j] = gl[d - 3, j]
    if nd == 0:
        integrate0(m0, n0, E, fz, lP, geo, N, yL, Fn)
    else:
        integrate_tan(m0, n0, E, fz, lP, geo, N, Tn, dn, dE, dfz, dlP, yL, Fn)
    q = np.empty(3)
    dq = np.empty((nd, 3))
    for j in range(3):
        a = yL[j]
        for k in range(3):
            a += yL[3 + 3 * j + k] * off[k]
        q[j] = a
        for d in range(nd):
            a = Tn[d, j]
            for k in range(3):
                a += Tn[d, 3 + 3 * j + k] * off[k]
            dq[d, j] = a
    for i in range(3):
        r[i] = yL[12 + i] - M[i]
        a = 0.0
        for j in range(3):
            a += Sp[i, j] * (q[j] - tp[j])
        r[3 + i] = a
        for d in range(nd):
            J[i, d] = Tn[d, 12 + i]
            a = 0.0
            for j in range(3):
                a += Sp[i, j] * dq[d, j]
            J[3 + i, d] = a
    if wR > 0.0:
        sc = wR * geo[GEO_L]
        Em = np.empty((3, 3))
        for d in range(-1, nd):
            for i in range(3):
                for j in range(3):
                    s = 0.0
                    for k in range(3):
                        s += tR[k, i] * (yL[3 + 3 * k + j] if d < 0 else Tn[d, 3 + 3 * k + j])
                    Em[i, j] = s
            a0 = sc * 0.5 * (Em[2, 1] - Em[1, 2])
            a1 = sc * 0.5 * (Em[0, 2] - Em[2, 0])
            a2 = sc * 0.5 * (Em[1, 0] - Em[0, 1])
            if d < 0:
                r[6], r[7], r[8] = a0, a1, a2
            else:
                J[6, d], J[7, d], J[8, d] = a0, a1, a2
    return E


@njit(cache=True)
def _ik_merit(r, nr, L, scale):
    """Tip error squared [m^2] plus the equilibrium residual expressed as a length."""
    phi = (L * _residual(r, scale, r[:nr])) ** 2
    for i in range(3, nr):
        phi += r[i] * r[i]
    return phi


@njit(cache=True)
def inverse(tp, Sp, tR, wR, P, m0, F, M, Fn, off, lo, hi, geo, gfz, gl, elaw, N, tol, max_iter, pos_tol, J, have_J, yL, info):
    """Bounded inverse statics: group pressures P [Pa] in [lo, hi] that put the tip at tp.

    The tip is the tracked point p(L) + R(L) off (off [m] in the tip frame; zeros: the rod's end).

    Unknowns (m0, P) together. The equilibrium rows are eliminated exactly from the linearised
    problem (d m0 = -A^-1 (rm + B dP)), leaving a G-variable bounded Levenberg-Marquardt step on
    the tip error. The Jacobian J (3+nq, 3+G) is quasi-Newton: taken from the caller when
    have_J (the previous point of a trajectory), Broyden-updated after every cheap trial
    integration, and recomputed exactly (tangents) only when a step fails or progress slows.
    P, m0 and J are the warm start on entry and the answer on exit. An unreachable target ends
    at the nearest admissible point found (a stationary point of the bounded least squares),
    solved to equilibrium, with converged = False. With wR > 0 the orientation tR is matched in
    least squares with weight wR (1 rad of error counts as wR*L metres). The tip error is measured
    as |Sp (tip - tp)|: Sp = I is metres; another Sp (smallest singular value 1, so that
    |Sp e| < pos_tol implies |e| < pos_tol) chooses which nearest admissible point an unreachable
    target ends at.
    info = [converged, tip error m, orientation error rad, iterations, equilibrium residual,
    exact Jacobians].

    Long on purpose: numba compiles one function into one loop without call overhead, and the
    scratch arrays are allocated once here, outside the iteration (the hot path).
    """
    # long: the reason is the docstring's last paragraph
    G = P.shape[0]
    nv = 3 + G
    nq = 6 if wR > 0.0 else 3
    nr = 3 + nq
    L = geo[GEO_L]
    T = np.empty((nv, 15))
    r = np.zeros(9)
    rt = np.zeros(9)
    Jt = np.empty((9, nv))
    yt = np.empty(15)
    Pt = np.empty(G)
    mt = np.empty(3)
    s = np.empty(nv)
    w = np.empty(nv)
    res_m = np.inf
    for g in range(G):
        P[g] = min(max(P[g], lo[g]), hi[g])
    fresh = not have_J
    E = _ik_eval(m0, P, F, M, Fn, off, tp, Sp, tR, wR, geo, gfz, gl, elaw, N, fresh, yL, T, r, J)
    nexact = 1 if fresh else 0
    lam = 0.0
    it = 0
    converged = False
    A = np.empty((3, 3))
    X = np.empty((3, 1 + G))
    col = np.empty(3)
    sol = np.empty(3)
    rr = np.empty(6)
    Jr = np.empty((6, G))
    H = np.empty((G, G))
    gr = np.empty(G)
    xb = np.empty(G)
    lob = np.empty(G)
    hib = np.empty(G)
    dxb = np.empty(G)
    fails = 0
    dp_prev = np.inf
    while it < max_iter:
        scale = moment_scale(geo, E)
        res_m = _residual(r, scale, yL)
        perr = np.sqrt(r[3] ** 2 + r[4] ** 2 + r[5] ** 2)
        oerr = 0.0
        if wR > 0.0:
            oerr = np.sqrt(r[6] ** 2 + r[7] ** 2 + r[8] ** 2) / (wR * L)
        if res_m < tol and perr < pos_tol and (wR == 0.0 or oerr < 1e-7):
            converged = True
            break
        phi = _ik_merit(r, nr, L, scale)
        it += 1
        # eliminate the equilibrium rows of the linearisation
        for i in range(3):
            for j in range(3):
                A[i, j] = J[i, j]
        ok = True
        for c in range(1 + G):
            for i in range(3):
                col[i] = r[i] if c == 0 else J[i, 2 + c]
            if not solve_small(A, col, sol):
                ok = False
                break
            for i in range(3):
                X[i, c] = sol[i]
        if not ok:
            if fresh:
                break
            E = _ik_eval(m0, P, F, M, Fn, off, tp, Sp, tR, wR, geo, gfz, gl, elaw, N, True, yL, T, r, J)
            nexact += 1
            fresh = True
            continue
        for i in range(nq):
            a = r[3 + i]
            for k in range(3):
                a -= J[3 + i, k] * X[k, 0]
            rr[i] = a
            for g in range(G):
                a = J[3 + i, 3 + g]
                for k in range(3):
                    a -= J[3 + i, k] * X[k, 1 + g]
                Jr[i, g] = a * 1e5  # per bar: well scaled
        for a_ in range(G):
            a = 0.0
            for i in range(nq):
                a += Jr[i, a_] * rr[i]
            gr[a_] = a
            for b in range(G):
                a = 0.0
                for i in range(nq):
                    a += Jr[i, a_] * Jr[i, b]
                H[a_, b] = a
            xb[a_] = P[a_] * 1e-5
            lob[a_] = lo[a_] * 1e-5
            hib[a_] = hi[a_] * 1e-5
        _box_step(H, gr, lam, xb, lob, hib, dxb)
        for g in range(G):
            Pt[g] = min(max(P[g] + dxb[g] * 1e5, lo[g]), hi[g])
        for i in range(3):
            a = X[i, 0]
            for g in range(G):
                a += X[i, 1 + g] * (Pt[g] - P[g])
            mt[i] = m0[i] - a
        Et = _ik_eval(mt, Pt, F, M, Fn, off, tp, Sp, tR, wR, geo, gfz, gl, elaw, N, False, yt, T, rt, Jt)
        phit = _ik_merit(rt, nr, L, moment_scale(geo, Et))
        if np.isfinite(phit) and phit < phi:
            # Broyden update J += (dr - J s) (W s)^T / (s^T W s), W weighting m0 in units of
            # the moment scale and P in bar, so that neither block swamps the other
            ss = 0.0
            for i in range(3):
                s[i] = mt[i] - m0[i]
                w[i] = 1.0 / (scale * scale)
            for g in range(G):
                s[3 + g] = Pt[g] - P[g]
                w[3 + g] = 1e-10
            for v_ in range(nv):
                ss += w[v_] * s[v_] * s[v_]
            if ss > 0.0:
                for i in range(nr):
                    Js = 0.0
                    for v_ in range(nv):
                        Js += J[i, v_] * s[v_]
                    f = (rt[i] - r[i] - Js) / ss
                    for v_ in range(nv):
                        J[i, v_] += f * w[v_] * s[v_]
            for g in range(G):
                P[g] = Pt[g]
            for i in range(3):
                m0[i] = mt[i]
            for i in range(nr):
                r[i] = rt[i]
            for q in range(15):
                yL[q] = yt[q]
            E = Et
            lam = lam * 0.25 if lam > 1e-8 else 0.0
            fails = 0
            dp = 0.0
            for g in range(G):
                dp = max(dp, abs(s[3 + g]))
            dp *= 1e-5  # bar
            if phit > 0.25 * phi and (phi - phit <= 2e-9 * np.sqrt(phi) or dp < 1e-6):
                break  # stationary at a non-zero distance (gain < 1 nm or steps < 1e-6 bar): nearest admissible
            # progress is slow when the steps stop shrinking fast (not when phi stops falling:
            # towards an unreachable target phi tends to the squared distance, not to zero)
            slow = dp > 0.2 * dp_prev
            dp_prev = dp
            if slow and not fresh:
                E = _ik_eval(m0, P, F, M, Fn, off, tp, Sp, tR, wR, geo, gfz, gl, elaw, N, True, yL, T, r, J)
                nexact += 1
                fresh = True
            else:
                fresh = False
        elif not fresh:
            E = _ik_eval(m0, P, F, M, Fn, off, tp, Sp, tR, wR, geo, gfz, gl, elaw, N, True, yL, T, r, J)
            nexact += 1
            fresh = True
        else:
            fails += 1
            if fails > 12:
                break
            lam = 1e-3 if lam == 0.0 else lam * 8.0
    res_m = _residual(r, moment_scale(geo, E), yL)
    if not converged and res_m < tol:
        # the loop can stop on a step that already met the tolerances (stationary, or the
        # iteration limit) before its top checked them: check the point it ended at
        perr = np.sqrt(r[3] ** 2 + r[4] ** 2 + r[5] ** 2)
        oerr = np.sqrt(r[6] ** 2 + r[7] ** 2 + r[8] ** 2) / (wR * L) if wR > 0.0 else 0.0
        converged = perr < pos_tol and (wR == 0.0 or oerr < 1e-7)
    if not converged and not res_m < tol:
        # leave the answer in equilibrium, whatever the iteration left
        C = np.empty((6, 6))
        finfo = np.empty(4)
        forward(P, F, M, Fn, m0, np.zeros(_warm_size(G)), geo, gfz, gl, elaw, N, tol, 50, False, yL, C, finfo)
        res_m = finfo[1]
    perr = 0.0
    for j in range(3):
        a = yL[j] - tp[j]
        for k in range(3):
            a += yL[3 + 3 * j + k] * off[k]
        perr += a * a
    perr = np.sqrt(perr)
    info[0] = 1.0 if converged else 0.0
    info[1] = perr
    info[2] = 0.0
    info[3] = it
    info[4] = res_m
    info[5] = nexact
    return converged


@njit(cache=True)
def remember_ik(P, m0, J, to_cmd, lo, hi, info, P_cmd, ik_P, ik_m0, fw_m0, ws):
    """After an inverse solve: the commanded pressures P_cmd = clip(P * to_cmd, lo, hi); when
    the answer is an equilibrium (info[4] < 1e-6), it becomes the warm start of the next inverse
    (ik_P, ik_m0) and forward solve (fw_m0, ws with IK's dm(L)/dm0 and P). Returns that flag."""
    G = P.shape[0]
    for g in range(G):
        P_cmd[g] = min(max(P[g] * to_cmd, lo[g]), hi[g])
    if not info[4] < 1e-6:
        return False
    for g in range(G):
        ik_P[g] = P_cmd[g]
    for i in range(3):
        ik_m0[i] = m0[i]
        fw_m0[i] = m0[i]
    for q in range(ws.shape[0]):
        ws[q] = 0.0
    ws[0] = 1.0
    for i in range(3):
        for d in range(3):
            ws[2 + 3 * i + d] = J[i, d]
    for g in range(G):
        ws[11 + g] = P[g]
    return True
