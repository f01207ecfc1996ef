"""Numba kernels of a robot of S segments in series (docs/multisegment.md), built on the
single-segment kernels of softcli.core.kernels: each segment is integrated by kernels.integrate0
or kernels.integrate_tan, called, not copied.

The trick that lets the single-segment integrators serve: docs/model.md's statics are covariant under a
fixed rigid change of frame. Segment i is integrated in the frame of its base joint (p_j, R_j), held
at its nominal value: there its base state is (0, I, R_j^T m_j), its internal force R_j^T n_j and
its weight per length R_j^T w_i; a perturbation of the joint state enters as the tangent seed
(R_j^T dp, R_j^T dR, R_j^T dm) at s = 0, which integrate_tan accepts as it is (its seeds T are
arbitrary 15-vectors). The results are rotated back: p = p_j + R_j p~, R = R_j R~, m = R_j m~.

Joint conditions (total wrench n, m of docs/model.md, solid plus fluid): p, R, n and m are continuous at
a joint. Each segment's constitutive law uses its own groups' fluid force f_P and moment l_P and
its own E(p) (of its own groups' pressures); the fluid columns of a segment end on its end cap, so
the load they put on that cap is internal to the segment and needs no term, exactly as docs/model.md's
single end cap. (In terms of the solid's wrench n_s = n + R f_P: it jumps at each joint by
R (f_P,i - f_P,i+1), the end load of the ending chambers less the start load of the next ones.)
A point wrench (F_k, M_k) at the end of segment k makes n(s) jump by -F_k and m(s) by -M_k there:
n(s) = sum_{k: s_k >= s} F_k + the weight of all that lies distal of s, known in closed form, so
the shooting problem keeps docs/model.md's three unknowns m(0).

Packed robot (softcli.multiseg builds it):
  geos  (S, GEO_SIZE)    each segment's geo of softcli.core.layout (W in the base frame)
  gfzs  (G,), gls (G, 3) every group's fluid force and moment per Pa, groups numbered across the robot
  elaws (S, ELAW_SIZE)   each segment's E(p) law
  gofs  (S + 1,) int64   segment i owns the groups gofs[i]:gofs[i+1]
  F, M  (S, 3)           point force [N] and moment [N m] at each segment's end (base frame); the
                         last row is the tip load
Tangent directions (nd): T0 (nd, 15) seeds at s = 0; dnseg (nd, S, 3) the seed of n within each
segment (base frame, constant along it); jm (nd, S, 3) a jump of dm at the start of each segment;
pg (nd,) the group a direction perturbs (its pressure by 1 Pa), or -1.

numba's cache is keyed on this file only, not on kernels.py whose functions these call: `_guard_cache`
drops this file's cached kernels when kernels.py or layout.py has changed since they were compiled.
"""
import hashlib
import os

import numpy as np
from numba import njit, prange

from .kernels import fluid_loads, integrate, integrate0, integrate_tan, modulus, solve_small
from .layout import ELAW_PMODE, GEO_KBT, GEO_L, GEO_SIZE, GEO_W, PMODE_MAX

__all__ = ["chain", "ms_forward", "ms_compliance", "ms_jacobian", "ms_centreline", "ms_forward_batch", "ms_inverse"]


@njit(cache=True)
def _rt(R, x, out):
    """out = R^T x (R row-major in a 9-vector)."""
    for a in range(3):
        out[a] = R[a] * x[0] + R[3 + a] * x[1] + R[6 + a] * x[2]


@njit(cache=True)
def _base_forces(geos, F, nst):
    """n at the start of every segment: the end forces distal of it plus the distal weight."""
    S = geos.shape[0]
    acc = np.zeros(3)
    for i in range(S - 1, -1, -1):
        for j in range(3):
            acc[j] += F[i, j] + geos[i, GEO_W + j] * geos[i, GEO_L]
            nst[i, j] = acc[j]


@njit(cache=True)
def _at_base(geos, F, m0):
    """The start of an integration from the clamp: n at every segment's start, and the first
    joint (p = 0, R = I, m = m0)."""
    nst = np.empty((geos.shape[0], 3))
    _base_forces(geos, F, nst)
    Rj = np.zeros(9)
    for a in range(3):
        Rj[4 * a] = 1.0
    return nst, np.zeros(3), Rj, m0.copy()


@njit(cache=True)
def _segment_inputs(i, Rj, mj, P, geos, gfzs, gls, elaws, gofs, nst, gloc, mloc, nloc, lP, dEdP):
    """Segment i in its joint's frame: local geo (weight rotated), m~0, n~0, E [Pa], f_P,z; fills
    lP and dE/dP of its own groups (dEdP[:g1-g0])."""
    g0 = gofs[i]
    g1 = gofs[i + 1]
    for q in range(GEO_SIZE):
        gloc[q] = geos[i, q]
    w = np.empty(3)
    wl = np.empty(3)
    for j in range(3):
        w[j] = geos[i, GEO_W + j]
    _rt(Rj, w, wl)
    for j in range(3):
        gloc[GEO_W + j] = wl[j]
    _rt(Rj, mj, mloc)
    _rt(Rj, nst[i], nloc)
    Pi = P[g0:g1]
    E = modulus(Pi, elaws[i], dEdP[:g1 - g0])
    fz = fluid_loads(Pi, gfzs[g0:g1], gls[g0:g1], lP)
    return E, fz


@njit(cache=True)
def _to_base(pj, Rj, yl, y):
    """A local state yl (joint frame) as a base-frame state y: p = p_j + R_j p~, R = R_j R~, m = R_j m~.
    pj is None-like (zeros) for tangents."""
    for a in range(3):
        y[a] = pj[a] + Rj[3 * a] * yl[0] + Rj[3 * a + 1] * yl[1] + Rj[3 * a + 2] * yl[2]
        y[12 + a] = Rj[3 * a] * yl[12] + Rj[3 * a + 1] * yl[13] + Rj[3 * a + 2] * yl[14]
        for b in range(3):
            y[3 + 3 * a + b] = (Rj[3 * a] * yl[3 + b] + Rj[3 * a + 1] * yl[6 + b] + Rj[3 * a + 2] * yl[9 + b])


@njit(cache=True)
def _to_local(Rj, t, tl):
    """A base-frame tangent t as a tangent in the joint frame: R_j^T applied to dp, dR and dm."""
    for a in range(3):
        tl[a] = Rj[a] * t[0] + Rj[3 + a] * t[1] + Rj[6 + a] * t[2]
        tl[12 + a] = Rj[a] * t[12] + Rj[3 + a] * t[13] + Rj[6 + a] * t[14]
        for b in range(3):
            tl[3 + 3 * a + b] = Rj[a] * t[3 + b] + Rj[3 + a] * t[6 + b] + Rj[6 + a] * t[9 + b]


@njit(cache=True)
def chain(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, ends, Tends, Es):
    """Integrate all segments from the base moment m0; ends (S, 15) receives the base-frame state
    at every segment's end (a joint moment M[k] applied past end k), Tends (S, nd, 15) the tangents
    there (nd = T0.shape[0]; none when 0), Es (S,) each segment's E [Pa]. Returns the residual of
    the tip's boundary condition, max |m(L) - M[S-1]| [N m]."""
    S = geos.shape[0]
    nd = T0.shape[0]
    nst, pj, Rj, mj = _at_base(geos, F, m0)
    Tg = T0.copy()
    Gmax = 0
    for i in range(S):
        Gmax = max(Gmax, gofs[i + 1] - gofs[i])
    dEdP = np.empty(max(Gmax, 1))
    gloc = np.empty(GEO_SIZE)
    mloc = np.empty(3)
    nloc = np.empty(3)
    lP = np.empty(3)
    yl = np.empty(15)
    y = np.empty(15)
    Tl = np.empty((nd, 15))
    dn = np.empty((nd, 3))
    dE = np.empty(nd)
    dfz = np.empty(nd)
    dlP = np.empty((nd, 3))
    t = np.empty(15)
    nofn = np.zeros((0, 3))
    zero3 = np.zeros(3)
    for i in range(S):
        if i > 0:  # a point moment at the previous end: m(s+) = m(s-) - M
            for j in range(3):
                mj[j] -= M[i - 1, j]
        E, fz = _segment_inputs(i, Rj, mj, P, geos, gfzs, gls, elaws, gofs, nst, gloc, mloc, nloc, lP, dEdP)
        Es[i] = E
        if nd == 0:
            integrate0(mloc, nloc, E, fz, lP, gloc, N, yl, nofn)
        else:
            g0 = gofs[i]
            g1 = gofs[i + 1]
            # E(p) of the "max" law at a tie (all of a segment's groups at 0, say) has no derivative:
            # each tied group gets the one-sided one of raising it alone (it becomes the maximum),
            # which is what leaving a bound needs; modulus gives it to the first of them only
            pm = -1.0
            dEm = 0.0
            if elaws[i, ELAW_PMODE] == PMODE_MAX:
                for q in range(g0, g1):
                    if P[q] > pm:
                        pm = P[q]
                    if dEdP[q - g0] != 0.0:
                        dEm = dEdP[q - g0]
            for d in range(nd):
                for q in range(15):
                    t[q] = Tg[d, q]
                for j in range(3):
                    t[12 + j] += jm[d, i, j]
                _to_local(Rj, t, Tl[d])
                _rt(Rj, dnseg[d, i], dn[d])
                g = pg[d]
                own = g >= g0 and g < g1
                dE[d] = (dEm if pm >= 0.0 and P[g] >= pm else dEdP[g - g0]) if own else 0.0
                dfz[d] = gfzs[g] if own else 0.0
                for j in range(3):
                    dlP[d, j] = gls[g, j] if own else 0.0
            integrate_tan(mloc, nloc, E, fz, lP, gloc, N, Tl, dn, dE, dfz, dlP, yl, nofn)
            for d in range(nd):
                _to_base(zero3, Rj, Tl[d], Tg[d])
                for q in range(15):
                    Tends[i, d, q] = Tg[d, q]
        _to_base(pj, Rj, yl, y)
        for q in range(15):
            ends[i, q] = y[q]
        for j in range(3):
            pj[j] = y[j]
            mj[j] = y[12 + j]
        for q in range(9):
            Rj[q] = y[3 + q]
    res = 0.0
    for j in range(3):
        a = abs(ends[S - 1, 12 + j] - M[S - 1, j])
        if not np.isfinite(a):
            return np.inf
        res = max(res, a)
    for q in range(15):
        if not np.isfinite(ends[S - 1, q]):
            return np.inf
    return res


@njit(cache=True)
def _scale(geos, Es):
    """The residual's unit [N m]: the moment that bends the stiffest-to-bend segment by ~1 rad over
    the robot's length (docs/model.md's moment_scale for one segment)."""
    Ltot = 0.0
    for i in range(geos.shape[0]):
        Ltot += geos[i, GEO_L]
    sc = np.inf
    for i in range(geos.shape[0]):
        sc = min(sc, Es[i] * min(geos[i, GEO_KBT], geos[i, GEO_KBT + 1]) / Ltot)
    return sc


@njit(cache=True)
def _m0_seeds(S, G, extra):
    """Seeds of the three base-moment directions followed by `extra` empty ones."""
    nd = 3 + extra
    T0 = np.zeros((nd, 15))
    for d in range(3):
        T0[d, 12 + d] = 1.0
    pg = np.full(nd, -1, dtype=np.int64)
    return T0, np.zeros((nd, S, 3)), np.zeros((nd, S, 3)), pg


@njit(cache=True)
def _newton(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws):
    """Newton on m0 with backtracking (each step a descent step of the residual). The Jacobian
    A = dm(L)/dm0 is exact (three tangents through every segment) or, when ws[0] == 1, the last
    solve's (ws[1:10]), Broyden-updated after every cheap trial integration and recomputed exactly
    when a step fails (as kernels.forward's warm path). On convergence ws keeps A.
    info = [converged, residual (|m(L) - M| over the moment scale), iterations, integrations]."""
    S = geos.shape[0]
    T0, dnseg, jm, pg = _m0_seeds(S, gfzs.shape[0], 0)
    Tends = np.empty((S, 3, 15))
    Es = np.empty(S)
    e0 = np.zeros((0, 15))
    d0 = np.zeros((0, S, 3))
    p0 = np.zeros(0, dtype=np.int64)
    Te0 = np.empty((S, 0, 15))
    et = np.empty((S, 15))
    A = ws[1:10].reshape(3, 3)
    r = np.empty(3)
    dx = np.empty(3)
    mt = np.empty(3)
    raw = chain(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, e0, d0, d0, p0, ends, Te0, Es)
    nint = 1
    it = 0
    scale = _scale(geos, Es)
    res = raw / scale
    converged = res < tol  # a warm start at the answer: no tangents at all
    have = ws[0] == 1.0
    fresh = False
    rt = np.inf
    while not converged and np.isfinite(res) and it < max_iter:
        it += 1
        if not have:
            chain(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, et, Tends, Es)
            nint += 1
            for a in range(3):
                for d in range(3):
                    A[a, d] = Tends[S - 1, d, 12 + a]
            have = True
            fresh = True
        for a in range(3):
            r[a] = -(ends[S - 1, 12 + a] - M[S - 1, a])
        if not solve_small(A, r, dx):
            if fresh:
                break
            have = False
            continue
        step = 2.0  # halved before the first trial: the full Newton step first
        rt = np.inf
        tries = 0
        while not rt < res and tries < (14 if fresh else 1):  # a stored Jacobian gets one trial
            step *= 0.5
            tries += 1
            for a in range(3):
                mt[a] = m0[a] + step * dx[a]
            rt = chain(mt, P, F, M, geos, gfzs, gls, elaws, gofs, N, e0, d0, d0, p0, et, Te0, Es) / scale
            nint += 1
        if not rt < res:
            if fresh:
                break
            have = False  # the stored Jacobian led astray: an exact one at the same point
            continue
        _broyden(A, step * dx, r, et[S - 1], M[S - 1])
        for a in range(3):
            m0[a] = mt[a]
        for i in range(S):
            for q in range(15):
                ends[i, q] = et[i, q]
        res = rt
        fresh = False
        converged = res < tol
    ws[0] = 1.0 if (converged and have) else 0.0
    _report(info, converged, res, it, nint)
    return converged


@njit(cache=True)
def _broyden(A, s, r_old, y_new, M_tip):
    """A += (df - A s) s^T / s^T s, df = f(new) - f(old), f = m(L) - M (r_old = -f(old))."""
    ss = s[0] * s[0] + s[1] * s[1] + s[2] * s[2]
    if not ss > 0.0:
        return
    for a in range(3):
        As = A[a, 0] * s[0] + A[a, 1] * s[1] + A[a, 2] * s[2]
        f = (y_new[12 + a] - M_tip[a] + r_old[a] - As) / ss
        for d in range(3):
            A[a, d] += f * s[d]


@njit(cache=True)
def _report(info, converged, res, it, nint):
    """info = [converged, residual over the moment scale, iterations, integrations]."""
    info[0] = 1.0 if converged else 0.0
    info[1] = res
    info[2] = it
    info[3] = nint


@njit(cache=True)
def _ramped(f, P, F, M, Ps, Fs, Ms):
    """Ps, Fs, Ms = f P, f F, f M: one stage of the continuation."""
    Ps[:] = f * P
    Fs[:, :] = f * F
    Ms[:, :] = f * M


@njit(cache=True)
def ms_forward(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws):
    """Shooting solve of the whole robot for pressures P [Pa] and end wrenches (F, M).

    m0 is the warm start on entry and the solution on exit. Newton from the given start; if it
    fails, continuation from the unloaded straight robot: pressures and loads ramped in 4, then 16
    stages, each warm-started from the last (as kernels.forward). ends (S, 15): every segment end's
    state. ws (10): the warm state of a trajectory, [have A, A = dm(L)/dm0], zeros for none.
    info as _newton's, iterations and integrations summed over the stages."""
    m_in = m0.copy()
    G = P.shape[0]
    predicted = _predict(P, m0, ws)
    if _newton(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws):
        _secant(P, m_in, m0, ws)
        return True
    its, nint = info[2], info[3]
    if predicted:  # a prediction that led astray: Newton from the last solution
        m0[:] = m_in
        if _newton(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws):
            _secant(P, m_in, m0, ws)
            info[2] += its
            info[3] += nint
            return True
        its += info[2]
        nint += info[3]
    ws[10] = 0.0
    ws[11 + G] = 0.0
    Ps, Fs, Ms = np.empty_like(P), np.empty_like(F), np.empty_like(M)
    ok = False
    for stages in (4, 16):
        m0[:] = 0.0
        ok = True
        k = 0
        while ok and k < stages:
            k += 1
            _ramped(k / stages, P, F, M, Ps, Fs, Ms)
            ws[0] = 0.0
            ok = _newton(m0, Ps, Fs, Ms, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws)
            its += info[2]
            nint += info[3]
        if ok:
            break
    if not ok:
        m0[:] = m_in
    else:
        _secant(P, m_in, m0, ws)  # (no previous point: only P is kept)
    info[2] = its
    info[3] = nint
    return ok


def ws_size(G):
    """Length of ms_forward's warm state for G groups (plain Python: no kernel call needed)."""
    return 12 + 4 * G


@njit(cache=True)
def _ws_size(G):
    """ws_size inside the kernels."""
    return 12 + 4 * G


@njit(cache=True)
def _predict(P, m0, ws):
    """m0 += S (P - P_last) when a secant estimate S = dm0/dP of the trajectory is kept and P is a
    step along it (every group within 0.2 bar of the last), as kernels.forward does. True if done."""
    G = P.shape[0]
    if not (ws[10] == 1.0 and ws[11 + G] == 1.0):
        return False
    dpmax = 0.0
    for g in range(G):
        dpmax = max(dpmax, abs(P[g] - ws[11 + g]))
    if not dpmax < 0.2e5:
        return False
    for i in range(3):
        a = m0[i]
        for g in range(G):
            a += ws[12 + G + i * G + g] * (P[g] - ws[11 + g])
        m0[i] = a
    return True


@njit(cache=True)
def _secant(P, m_prev, m0, ws):
    """After a converged solve at P whose start m_prev was the solution at the kept P_last (ws[10]):
    the Broyden update of S, S += (dm - S dP) dP^T / dP^T dP (the map P -> m0, P in bar); then
    P_last := P. Warm state ws (ws_size(G)): [have A, A (9), have P_last, P_last (G), have S, S (3G)]."""
    G = P.shape[0]
    if ws[10] == 1.0:
        dd = 0.0
        for g in range(G):
            dd += ((P[g] - ws[11 + g]) * 1e-5) ** 2
        if dd > 1e-16:
            if ws[11 + G] != 1.0:
                for q in range(3 * G):
                    ws[12 + G + q] = 0.0
            for i in range(3):
                Sd = 0.0
                for g in range(G):
                    Sd += ws[12 + G + i * G + g] * (P[g] - ws[11 + g])
                f = (m0[i] - m_prev[i] - Sd) / dd
                for g in range(G):
                    ws[12 + G + i * G + g] += f * (P[g] - ws[11 + g]) * 1e-10
            ws[11 + G] = 1.0
    for g in range(G):
        ws[11 + g] = P[g]
    ws[10] = 1.0


@njit(cache=True)
def _twist(ends, Tends, l, d, out):
    """The twist (dp, dtheta) at end l of tangent direction d: dtheta = vee of the skew part of dR R^T."""
    for a in range(3):
        out[a] = Tends[l, d, a]
        b = (a + 1) % 3
        c = (a + 2) % 3
        s = 0.0
        for k in range(3):  # (dR R^T)[c, b] - (dR R^T)[b, c]
            s += Tends[l, d, 3 + 3 * c + k] * ends[l, 3 + 3 * b + k] - Tends[l, d, 3 + 3 * b + k] * ends[l, 3 + 3 * c + k]
        out[3 + a] = 0.5 * s


@njit(cache=True)
def _tangent_pass(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, ends):
    """One integration with the given tangent directions at the equilibrium m0: the tangents at
    every end, and A = dm(L)/dm0 (the first three directions must be the base moments)."""
    S = geos.shape[0]
    Tends = np.empty((S, T0.shape[0], 15))
    chain(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, ends, Tends, np.empty(S))
    A = np.empty((3, 3))
    for a in range(3):
        for d in range(3):
            A[a, d] = Tends[S - 1, d, 12 + a]
    return Tends, A


@njit(cache=True)
def ms_compliance(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, ends, C):
    """Exact compliance (6S x 6S, base frame) at the equilibrium with base moment m0: block (l, k)
    maps a small wrench (dF, dM) at the end of segment k to the twist (dp, dtheta) of the end of
    segment l; the diagonal blocks are the compliances at each segment's end, the last the tip's.

    Directions: the three base moments, a unit force at each end (the seed of n over the segments
    proximal of it) and a unit moment at each joint (a jump of dm past it). Holding m(L) at the tip's
    M, each wrench moves m0 by x = -A^-1 dm_L (A = dm_L/dm0; for the tip moment x = A^-1 e_j); the
    twists follow from the same tangents. The derivative of the full nonlinear solution: it includes
    the geometric stiffness of gravity, pressure and the present loads."""
    S = geos.shape[0]
    nd = 3 + 3 * S + 3 * (S - 1)
    T0, dnseg, jm, pg = _m0_seeds(S, gfzs.shape[0], nd - 3)
    for k in range(S):
        for j in range(3):
            d = 3 + 3 * k + j
            for i in range(k + 1):
                dnseg[d, i, j] = 1.0
            if k < S - 1:
                jm[3 + 3 * S + 3 * k + j, k + 1, j] = -1.0
    Tends, A = _tangent_pass(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, ends)
    Zm = np.empty((S, 3, 6))  # twists of the base-moment directions at each end
    tw = np.empty(6)
    for l in range(S):
        for d in range(3):
            _twist(ends, Tends, l, d, tw)
            for q in range(6):
                Zm[l, d, q] = tw[q]
    col = np.empty(3)
    x = np.empty(3)
    for k in range(S):
        for c in range(6):
            # the direction of this wrench (-1: the tip moment, in the boundary condition)
            if c < 3:
                d = 3 + 3 * k + c
            elif k < S - 1:
                d = 3 + 3 * S + 3 * k + (c - 3)
            else:
                d = -1
            for a in range(3):
                if d >= 0:
                    col[a] = -Tends[S - 1, d, 12 + a]
                else:
                    col[a] = 1.0 if a == c - 3 else 0.0
            solve_small(A, col, x)
            for l in range(S):
                if d >= 0:
                    _twist(ends, Tends, l, d, tw)
                else:
                    for q in range(6):
                        tw[q] = 0.0
                for q in range(6):
                    s = tw[q]
                    for b in range(3):
                        s += Zm[l, b, q] * x[b]
                    C[6 * l + q, 6 * k + c] = s


@njit(cache=True)
def ms_jacobian(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, ends, J):
    """Exact Jacobian J (6, G) of the tip's twist (dp [m], dtheta [rad]) with respect to every
    group's pressure [Pa] at the equilibrium m0, the base moment following (m(L) held at M):
    J = Z_P - Z_m0 A^-1 dm_L/dP, from one integration with 3 + G tangents."""
    S = geos.shape[0]
    G = gfzs.shape[0]
    T0, dnseg, jm, pg = _m0_seeds(S, G, G)
    for g in range(G):
        pg[3 + g] = g
    Tends, A = _tangent_pass(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, ends)
    Zm = np.empty((3, 6))
    tw = np.empty(6)
    for d in range(3):
        _twist(ends, Tends, S - 1, d, tw)
        for q in range(6):
            Zm[d, q] = tw[q]
    col = np.empty(3)
    x = np.empty(3)
    for g in range(G):
        for a in range(3):
            col[a] = -Tends[S - 1, 3 + g, 12 + a]
        solve_small(A, col, x)
        _twist(ends, Tends, S - 1, 3 + g, tw)
        for q in range(6):
            s = tw[q]
            for b in range(3):
                s += Zm[b, q] * x[b]
            J[q, g] = s


@njit(cache=True)
def ms_centreline(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, store):
    """Integrate once at a known solution m0 and store the base-frame state at all S*N+1 nodes."""
    S = geos.shape[0]
    nst, pj, Rj, mj = _at_base(geos, F, m0)
    dEdP = np.empty(max(gfzs.shape[0], 1))
    gloc = np.empty(GEO_SIZE)
    mloc = np.empty(3)
    nloc = np.empty(3)
    lP = np.empty(3)
    yl = np.empty(15)
    loc = np.empty((N + 1, 15))
    y = np.empty(15)
    z3 = np.zeros((0, 3))
    z1 = np.zeros(0)
    for i in range(S):
        if i > 0:
            for j in range(3):
                mj[j] -= M[i - 1, j]
        E, fz = _segment_inputs(i, Rj, mj, P, geos, gfzs, gls, elaws, gofs, nst, gloc, mloc, nloc, lP, dEdP)
        integrate(mloc, nloc, E, fz, lP, gloc, N, np.zeros((0, 15)), z3, z1, z1, z3, yl, loc, z3)
        for k in range(N + 1):
            _to_base(pj, Rj, loc[k], y)
            for q in range(15):
                store[i * N + k, q] = y[q]
        for j in range(3):
            pj[j] = store[(i + 1) * N, j]
            mj[j] = store[(i + 1) * N, 12 + j]
        for q in range(9):
            Rj[q] = store[(i + 1) * N, 3 + q]


@njit(parallel=True, cache=True)
def ms_forward_batch(Ps, F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, nchunks, tips, Rs, m0s, conv):
    """Forward solves of many pressure sets (rows of Ps, Pa) over all cores, in nchunks contiguous
    chunks; within a chunk each solve warm-starts from the previous one, a failed one restarts cold."""
    B = Ps.shape[0]
    S = geos.shape[0]
    for c in prange(nchunks):
        lo = c * B // nchunks
        hi = (c + 1) * B // nchunks
        m0 = np.zeros(3)
        ends = np.empty((S, 15))
        info = np.empty(4)
        ws = np.zeros(_ws_size(Ps.shape[1]))
        for b in range(lo, hi):
            ok = ms_forward(m0, Ps[b], F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws)
            if not ok:
                m0[:] = 0.0
                ws[:] = 0.0
                ok = ms_forward(m0, Ps[b], F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws)
            for j in range(3):
                tips[b, j] = ends[S - 1, j]
                m0s[b, j] = m0[j]
            for q in range(9):
                Rs[b, q] = ends[S - 1, 3 + q]
            conv[b] = ok
            if not ok:
                m0[:] = 0.0


# ----------------------------------------------------------------------------- the redundant inverse
@njit(cache=True)
def _ik_point(m0, P, Ppa, tp, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, ends, Tends, Es, r, J):
    """At (m0, P [bar]): r = [m(L) - M (N m), tip - tp (m)] and its exact Jacobian J (6, 3 + G) with
    respect to (m0 [N m], P [bar]), from one integration with 3 + G tangents. Returns the
    equilibrium residual over the moment scale (inf when the integration blew up)."""
    S = geos.shape[0]
    G = P.shape[0]
    for g in range(G):
        Ppa[g] = P[g] * 1e5
    raw = chain(m0, Ppa, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, ends, Tends, Es)
    for a in range(3):
        r[a] = ends[S - 1, 12 + a] - M[S - 1, a]
        r[3 + a] = ends[S - 1, a] - tp[a]
        for d in range(3 + G):
            f = 1.0 if d < 3 else 1e5
            J[a, d] = Tends[S - 1, d, 12 + a] * f
            J[3 + a, d] = Tends[S - 1, d, a] * f
    if not np.isfinite(raw):
        return np.inf
    return raw / _scale(geos, Es)


@njit(cache=True)
def _ik_reduce(J, r, A, X, Jr, rr):
    """The equilibrium rows eliminated from the linearisation: X = A^-1 [r_eq, B] (A = dm(L)/dm0,
    B = dm(L)/dP), so that d m0 = -(X[:, 0] + X[:, 1:] dP); the tip error rr and its Jacobian Jr
    (3, G) per bar with m0 following. False when A is singular."""
    G = J.shape[1] - 3
    for i in range(3):
        for j in range(3):
            A[i, j] = J[i, j]
    col = np.empty(3)
    sol = np.empty(3)
    for c in range(1 + G):
        for i in range(3):
            col[i] = r[i] if c == 0 else J[i, 2 + c]
        if not solve_small(A, col, sol):
            return False
        for i in range(3):
            X[i, c] = sol[i]
    for i in range(3):
        a = r[3 + i]
        for k in range(3):
            a -= J[3 + i, k] * X[k, 0]
        rr[i] = a
        for g in range(G):
            a = J[3 + i, 3 + g]
            for k in range(3):
                a -= J[3 + i, k] * X[k, 1 + g]
            Jr[i, g] = a
    return True


@njit(cache=True)
def _box_eqp(H, g, C, c, neq, lo, hi, d, mu):
    """min g.d + d.H.d/2 subject to C[:neq] d = c[:neq] and lo <= d <= hi, from the feasible d given
    (a primal active set, Nocedal and Wright's 16.3, on a handful of variables): on the free
    variables the step to the minimum of the equality-constrained problem (its KKT system, the
    equality block regularised by a tiny -eps so that fewer free variables than equations still solve),
    taken as far as the first bound it meets, which is then held; at a minimum the held bound whose
    multiplier has the wrong sign is freed. mu (neq): the equality's multipliers
    (H d + g + C^T mu = the bounds' multipliers). d stays feasible throughout."""
    G = g.shape[0]
    fixed = np.empty(G, dtype=np.bool_)
    atlo = np.empty(G, dtype=np.bool_)
    for i in range(G):
        atlo[i] = d[i] <= lo[i]
        fixed[i] = atlo[i] or d[i] >= hi[i]
    for k in range(neq):
        mu[k] = 0.0
    idx = np.empty(G, dtype=np.int64)
    hmax = 0.0
    cmax = 0.0
    for i in range(G):
        hmax = max(hmax, abs(H[i, i]))
        for k in range(neq):
            cmax = max(cmax, abs(C[k, i]))
    eps = 1e-14 * cmax * cmax / max(hmax, 1e-300)  # moves p by ~1e-14 of the gradient: far below 1e-11
    for _pass in range(4 * G + 4):
        nf = 0
        for i in range(G):
            if not fixed[i]:
                idx[nf] = i
                nf += 1
        n = nf + neq
        K = np.zeros((n, n))
        b = np.zeros(n)
        x = np.empty(n)
        for a in range(nf):
            i = idx[a]
            s = g[i]
            for j in range(G):
                s += H[i, j] * d[j]
            b[a] = -s
            for q in range(nf):
                K[a, q] = H[i, idx[q]]
            K[a, a] += 1e-14 * hmax + 1e-300
            for k in range(neq):
                K[a, nf + k] = C[k, i]
                K[nf + k, a] = C[k, i]
        for k in range(neq):
            K[nf + k, nf + k] = -eps
        if n > 0:
            if not solve_small(K, b, x):
                return False
        for k in range(neq):
            mu[k] = x[nf + k]
        pmax = 0.0
        for a in range(nf):
            pmax = max(pmax, abs(x[a]))
        if pmax < 1e-11:
            worst = 1e-10
            wi = -1
            for i in range(G):
                if fixed[i]:
                    nu = g[i]
                    for j in range(G):
                        nu += H[i, j] * d[j]
                    for k in range(neq):
                        nu += C[k, i] * mu[k]
                    v = -nu if atlo[i] else nu  # held at a lower bound: nu >= 0; at an upper one: nu <= 0
                    if v > worst:
                        worst = v
                        wi = i
            if wi < 0:
                return True
            fixed[wi] = False
            continue
        tau = 1.0
        wi = -1
        for a in range(nf):
            i = idx[a]
            if x[a] < 0.0 and d[i] + x[a] < lo[i]:
                t = (lo[i] - d[i]) / x[a]
                if t < tau:
                    tau, wi = t, i
            elif x[a] > 0.0 and d[i] + x[a] > hi[i]:
                t = (hi[i] - d[i]) / x[a]
                if t < tau:
                    tau, wi = t, i
        tau = max(tau, 0.0)
        for a in range(nf):
            d[idx[a]] += tau * x[a]
        if wi >= 0:
            fixed[wi] = True
            atlo[wi] = d[wi] - lo[wi] < hi[wi] - d[wi]
            d[wi] = lo[wi] if atlo[wi] else hi[wi]
    return True


@njit(cache=True)
def _bfgs(H, s, y, Hs):
    """Powell-damped BFGS update of H (kept positive definite) with step s and gradient change y."""
    G = s.shape[0]
    sHs = 0.0
    sy = 0.0
    for i in range(G):
        a = 0.0
        for j in range(G):
            a += H[i, j] * s[j]
        Hs[i] = a
        sHs += s[i] * a
        sy += s[i] * y[i]
    if not sHs > 1e-300:
        return
    if sy < 0.2 * sHs:
        th = 0.8 * sHs / (sHs - sy)
        sy = 0.0
        for i in range(G):
            y[i] = th * y[i] + (1.0 - th) * Hs[i]
            sy += s[i] * y[i]
    if not sy > 1e-300:
        return
    for i in range(G):
        for j in range(G):
            H[i, j] += y[i] * y[j] / sy - Hs[i] * Hs[j] / sHs


def hs_size(G):
    """Length of ms_inverse's warm state for G groups."""
    return 2 + G * G + 6 * (3 + G)


@njit(cache=True)
def _trial(m0, P, X, dP, lo, hi, Pt, mt):
    """Pt = clip(P + dP), mt = m0 - (X[:, 0] + X[:, 1:] (Pt - P)): a step with m0 following the
    linearised equilibrium. Returns max |Pt - P| [bar]."""
    G = P.shape[0]
    dmax = 0.0
    for g in range(G):
        Pt[g] = min(max(P[g] + dP[g], lo[g]), hi[g])
        dmax = max(dmax, abs(Pt[g] - P[g]))
    for i in range(3):
        a = X[i, 0]
        for g in range(G):
            a += X[i, 1 + g] * (Pt[g] - P[g])
        mt[i] = m0[i] - a
    return dmax


@njit(cache=True)
def _normal_step(Jr, rr, lam, lo, hi, P, HtH, gg, dlo, dhi, v, mu):
    """The bounded Levenberg-Marquardt step v on the tip error: min |Jr v + rr|^2 + lam sum_g
    (Jr^T Jr)_gg v_g^2 within the bounds (_box_eqp from v = 0)."""
    G = P.shape[0]
    for a_ in range(G):
        s = 0.0
        for i in range(3):
            s += Jr[i, a_] * rr[i]
        gg[a_] = s
        for b_ in range(G):
            s = 0.0
            for i in range(3):
                s += Jr[i, a_] * Jr[i, b_]
            HtH[a_, b_] = s
        v[a_] = 0.0
        dlo[a_] = lo[a_] - P[a_]
        dhi[a_] = hi[a_] - P[a_]
    for a_ in range(G):
        HtH[a_, a_] *= 1.0 + lam
    return _box_eqp(HtH, gg, Jr, rr, 0, dlo, dhi, v, mu)


@njit(cache=True)
def ms_inverse(tp, P, m0, ref, wts, lo, hi, F, M, geos, gfzs, gls, elaws, gofs, N, tol, pos_tol, step_tol,
               max_iter, secondary, reach_first, hs, ends, info):
    """The redundant bounded inverse: pressures P [bar] in [lo, hi] that put the tip at tp [m] and,
    among all that do, minimise f = sum_g wts_g (P_g - ref_g)^2 / 2 (docs/multisegment.md).

    Unknowns (m0, P) together, as kernels.inverse: each iteration linearises the equilibrium and
    the tip at the present point (one integration with 3 + G tangents) and eliminates the
    equilibrium rows (d m0 = -A^-1 (r_eq + B dP)). The step dP is a composite SQP step (Byrd and
    Omojokun's): a normal step v, the bounded Levenberg-Marquardt step on the tip error, then the
    minimum of grad f.dP + dP.H.dP/2 within the bounds with the linearised tip moving as v moves it
    (_box_eqp from v, which is feasible for it), H a damped-BFGS estimate of the reduced Lagrangian's
    Hessian (as SLSQP's). It is line-searched on the merit f + rho |violation| (tip error plus the
    equilibrium residual as a length), with a second-order correction (a normal step at the trial
    point) when the trial alone is rejected. reach_first: normal steps alone until the tip is within
    1e-7 m (from a start far from the target, the objective's pull can end the steps on bounds short
    of it), then the composite ones; secondary False: normal steps alone. Normal steps alone end,
    for an unreachable target, at the nearest admissible point (a stationary point of the bounded
    least squares), converged False.
    P and m0 are the start on entry (m0 need not be the equilibrium) and the answer on exit;
    hs (hs_size(G)) is the warm state [have H, H (G*G), have J, J (6 (3 + G))]: the last solve's H
    and the exact Jacobian at its answer, which a start from that answer uses instead of integrating
    the tangents again (the Jacobian does not depend on the target). Converged: equilibrium within
    tol, tip within pos_tol and the last composite step below step_tol [bar].
    info = [converged, tip error m, equilibrium residual, iterations, objective, integrations, why the
    iteration ended (`why` below)].

    Long on purpose, as kernels.inverse: one compiled loop with its scratch arrays allocated once."""
    # long: the reason is the docstring's last paragraph
    S = geos.shape[0]
    G = P.shape[0]
    nv = 3 + G
    Ltot = 0.0
    for i in range(S):
        Ltot += geos[i, GEO_L]
    for g in range(G):
        P[g] = min(max(P[g], lo[g]), hi[g])
    H = hs[1:1 + G * G].reshape(G, G)
    fresh_H = hs[0] != 1.0
    Jw = hs[2 + G * G:2 + G * G + 6 * nv].reshape(6, nv)  # the exact Jacobian at the last answer
    have_J = hs[1 + G * G] == 1.0
    if fresh_H:
        for i in range(G):
            for j in range(G):
                H[i, j] = wts[i] if i == j else 0.0
    T0, dnseg, jm, pg = _m0_seeds(S, G, G)
    for g in range(G):
        pg[3 + g] = g
    Tends = np.empty((S, nv, 15))
    Es = np.empty(S)
    Ppa = np.empty(G)
    r = np.empty(6)
    J = np.empty((6, nv))
    rt = np.empty(6)
    Jt = np.empty((6, nv))
    et = np.empty((S, 15))
    rs = np.empty(6)
    Js = np.empty((6, nv))
    es = np.empty((S, 15))
    A = np.empty((3, 3))
    X = np.empty((3, 1 + G))
    Jr = np.empty((3, G))
    rr = np.empty(3)
    Xs = np.empty((3, 1 + G))
    Jrs = np.empty((3, G))
    rrs = np.empty(3)
    gf = np.empty(G)
    gl_old = np.empty(G)
    sP = np.empty(G)
    yv = np.empty(G)
    Hs = np.empty(G)
    d = np.empty(G)
    v = np.empty(G)
    cv = np.empty(3)
    dlo = np.empty(G)
    dhi = np.empty(G)
    mu = np.zeros(3)
    mu0 = np.zeros(3)
    Pt = np.empty(G)
    mt = np.empty(3)
    Ps = np.empty(G)
    ms = np.empty(3)
    HtH = np.empty((G, G))
    gg = np.empty(G)
    # the start in equilibrium (one integration when m0 already is)
    finfo = np.empty(4)
    fws = np.zeros(_ws_size(G))
    for g in range(G):
        Ppa[g] = P[g] * 1e5
    if not ms_forward(m0, Ppa, F, M, geos, gfzs, gls, elaws, gofs, N, tol, 50, ends, finfo, fws):
        m0[:] = 0.0
        fws[:] = 0.0
        ms_forward(m0, Ppa, F, M, geos, gfzs, gls, elaws, gofs, N, tol, 50, ends, finfo, fws)
    nint = finfo[3]
    if have_J:  # the start is the last answer: its exact Jacobian (independent of the target) serves
        for i in range(6):
            for q in range(nv):
                J[i, q] = Jw[i, q]
        for a in range(3):
            r[a] = ends[S - 1, 12 + a] - M[S - 1, a]
            r[3 + a] = ends[S - 1, a] - tp[a]
        res = finfo[1]
    else:
        res = _ik_point(m0, P, Ppa, tp, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, ends, Tends, Es,
                        r, J)
        nint += 1
    it = 0
    converged = False
    pending = False
    rho = 0.0
    lam = 1e-2  # Marquardt's start: short first normal steps (each a share of the diagonal)
    fails = 0
    h_resets = 0
    reach = reach_first
    why = 5  # why the iteration ended: 1 the composite step below step_tol, 2 stationary, 3 no step within
    # the bounds, 4 no step reduces the tip error, 5 max_iter, 6 singular, 7 reached (secondary False),
    # 8 no composite step descends
    while it < max_iter and np.isfinite(res):
        if not _ik_reduce(J, r, A, X, Jr, rr):
            why = 6
            break
        perr = np.sqrt(r[3] ** 2 + r[4] ** 2 + r[5] ** 2)
        viol = perr + Ltot * res
        f0 = 0.0
        for g in range(G):
            gf[g] = wts[g] * (P[g] - ref[g])
            f0 += 0.5 * wts[g] * (P[g] - ref[g]) ** 2
        if pending:  # the BFGS update of the last accepted step: the Lagrangian's gradient change at its mu
            for g in range(G):
                a = gf[g]
                for k in range(3):
                    a += Jr[k, g] * mu[k]
                yv[g] = a - gl_old[g]
            _bfgs(H, sP, yv, Hs)
            fresh_H = False
            pending = False
        if reach and perr < 1e-7 and res < tol:
            reach = False
        if not secondary and perr < pos_tol and res < tol:
            converged = True
            why = 7
            break
        it += 1
        composite = secondary and not reach
        _normal_step(Jr, rr, 1e-10 if composite else lam, lo, hi, P, HtH, gg, dlo, dhi, v, mu0)
        if composite:
            for i in range(3):
                a = 0.0
                for g in range(G):
                    a += Jr[i, g] * v[g]
                cv[i] = a
            for g in range(G):
                d[g] = v[g]
            _box_eqp(H, gf, Jr, cv, 3, dlo, dhi, d, mu)
            dmax = 0.0
            for g in range(G):
                dmax = max(dmax, abs(d[g]))
            if dmax < step_tol and perr < pos_tol and res < tol:
                converged = True
                why = 1
                break
            if dmax > 0.5:  # at most half a bar per step
                for g in range(G):
                    d[g] *= 0.5 / dmax
            rho = max(rho, 2.0 * np.sqrt(mu[0] ** 2 + mu[1] ** 2 + mu[2] ** 2) + 1e-6)
            lin = 0.0  # the linearised tip error after the step
            for i in range(3):
                a = rr[i]
                for g in range(G):
                    a += Jr[i, g] * d[g]
                lin += a * a
            D = -rho * (viol - np.sqrt(lin))
            for g in range(G):
                D += gf[g] * d[g]
            phi0 = f0 + rho * viol
            for g in range(G):
                a = gf[g]
                for k in range(3):
                    a += Jr[k, g] * mu[k]
                gl_old[g] = a
            alpha = 1.0
            accepted = 0  # 1: the trial, 2: its correction
            for _ls in range(12):
                for g in range(G):
                    v[g] = alpha * d[g]
                _trial(m0, P, X, v, lo, hi, Pt, mt)
                rest = _ik_point(mt, Pt, Ppa, tp, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, et,
                                 Tends, Es, rt, Jt)
                nint += 1
                if np.isfinite(rest):
                    ft = 0.0
                    for g in range(G):
                        ft += 0.5 * wts[g] * (Pt[g] - ref[g]) ** 2
                    violt = np.sqrt(rt[3] ** 2 + rt[4] ** 2 + rt[5] ** 2) + Ltot * rest
                    if ft + rho * violt <= phi0 + 1e-4 * alpha * min(D, 0.0):
                        accepted = 1
                        break
                    if _ik_reduce(Jt, rt, A, Xs, Jrs, rrs):  # the second-order correction
                        _normal_step(Jrs, rrs, 1e-10, lo, hi, Pt, HtH, gg, dlo, dhi, v, mu0)
                        _trial(mt, Pt, Xs, v, lo, hi, Ps, ms)
                        rest = _ik_point(ms, Ps, Ppa, tp, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg,
                                         es, Tends, Es, rs, Js)
                        nint += 1
                        if np.isfinite(rest):
                            ft = 0.0
                            for g in range(G):
                                ft += 0.5 * wts[g] * (Ps[g] - ref[g]) ** 2
                            violt = np.sqrt(rs[3] ** 2 + rs[4] ** 2 + rs[5] ** 2) + Ltot * rest
                            if ft + rho * violt <= phi0 + 1e-4 * alpha * min(D, 0.0):
                                accepted = 2
                                break
                alpha *= 0.5
            if accepted > 0:
                for g in range(G):
                    new = Pt[g] if accepted == 1 else Ps[g]
                    sP[g] = new - P[g]
                    P[g] = new
                for i in range(3):
                    m0[i] = mt[i] if accepted == 1 else ms[i]
                for i in range(6):
                    r[i] = rt[i] if accepted == 1 else rs[i]
                    for v_ in range(nv):
                        J[i, v_] = Jt[i, v_] if accepted == 1 else Js[i, v_]
                for i in range(S):
                    for q in range(15):
                        ends[i, q] = et[i, q] if accepted == 1 else es[i, q]
                res = rest
                pending = True
                continue
            if not fresh_H and h_resets < 3:  # the Hessian estimate led astray: start it again
                h_resets += 1
                for i in range(G):
                    for j in range(G):
                        H[i, j] = wts[i] if i == j else 0.0
                fresh_H = True
                continue
            why = 8
            break
        # a normal step alone, accepted when it reduces the violation
        dmax = _trial(m0, P, X, v, lo, hi, Pt, mt)
        if dmax < 1e-12:
            why = 3  # the bounds hold every group where it is: stationary (the nearest admissible point)
            break
        rest = _ik_point(mt, Pt, Ppa, tp, F, M, geos, gfzs, gls, elaws, gofs, N, T0, dnseg, jm, pg, et, Tends, Es,
                         rt, Jt)
        nint += 1
        violt = np.sqrt(rt[3] ** 2 + rt[4] ** 2 + rt[5] ** 2) + Ltot * rest
        if np.isfinite(rest) and violt < viol:
            for g in range(G):
                P[g] = Pt[g]
            for i in range(3):
                m0[i] = mt[i]
            for i in range(6):
                r[i] = rt[i]
                for v_ in range(nv):
                    J[i, v_] = Jt[i, v_]
            for i in range(S):
                for q in range(15):
                    ends[i, q] = et[i, q]
            res = rest
            lam = max(lam * 0.2, 1e-12)
            fails = 0
            if violt > 0.25 * viol and (viol - violt <= 1e-12 + 1e-9 * viol or dmax < 1e-9):
                why = 2
                break  # stationary at a distance: the nearest admissible point
        else:
            fails += 1
            if fails > 12:
                why = 4
                break
            lam *= 10.0
    if not converged and not res < tol:
        # leave the answer in equilibrium, whatever the iteration left
        for g in range(G):
            Ppa[g] = P[g] * 1e5
        fws[:] = 0.0
        ms_forward(m0, Ppa, F, M, geos, gfzs, gls, elaws, gofs, N, tol, 50, ends, finfo, fws)
        res = finfo[1]
        nint += finfo[3]
    perr = 0.0
    fv = 0.0
    for q in range(3):
        perr += (ends[S - 1, q] - tp[q]) ** 2
    for g in range(G):
        fv += 0.5 * wts[g] * (P[g] - ref[g]) ** 2
    hs[0] = 1.0 if converged and secondary else 0.0
    hs[1 + G * G] = 1.0 if converged and secondary and res < tol else 0.0
    for i in range(6):
        for q in range(nv):
            Jw[i, q] = J[i, q]
    if not converged and not secondary:
        converged = np.sqrt(perr) < pos_tol and res < tol
    info[0] = 1.0 if converged else 0.0
    info[1] = np.sqrt(perr)
    info[2] = res
    info[3] = it
    info[4] = fv
    info[5] = nint
    info[6] = why
    return converged



_KERNELS = (_rt, _base_forces, _at_base, _report, _ramped, _segment_inputs, _to_base, _to_local, chain, _scale,
            _m0_seeds, _newton, _broyden, ms_forward, _ws_size, _predict, _secant, _twist, _tangent_pass,
            ms_compliance, ms_jacobian, ms_centreline, ms_forward_batch, _ik_point, _ik_reduce, _box_eqp, _bfgs,
            _trial, _normal_step, ms_inverse)


def _guard_cache() -> None:
    """Drop this file's cached kernels when a file they call into changed since they were cached.

    numba stamps a cache with its own source file only; these kernels compile kernels.py's
    integrators into themselves, so an edit there would otherwise leave them stale. The stamp of
    kernels.py and layout.py is kept beside the cache (a file `multiseg_kernels.deps`)."""
    here = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha256()
    for name in ("kernels.py", "layout.py"):
        with open(os.path.join(here, name), "rb") as f:
            h.update(f.read())
    stamp = h.hexdigest()
    try:
        path = os.path.join(chain._cache.cache_path, "multiseg_kernels.deps")
        old = open(path).read() if os.path.isfile(path) else ""
        if old != stamp:
            for k in _KERNELS:
                k._cache.flush()
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "w") as f:
                f.write(stamp)
    except (OSError, AttributeError):  # pragma: no cover - a read-only cache or other numba internals
        pass


_guard_cache()
