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
from .layout import GEO_KBT, GEO_L, GEO_SIZE, GEO_W

__all__ = ["chain", "ms_forward", "ms_compliance", "ms_jacobian", "ms_centreline", "ms_forward_batch"]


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
            for d in range(nd):
                for q in range(15):
                    t[q] = Tg[d, q]
                for j in range(3):
                    t[12 + j] += jm[d, i, j]
                _to_local(Rj, t, Tl[d])
                _rt(Rj, dnseg[d, i], dn[d])
                g = pg[d]
                own = g >= g0 and g < g1
                dE[d] = dEdP[g - g0] if own else 0.0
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
    if _newton(m0, P, F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws):
        return True
    its, nint = info[2], info[3]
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
    info[2] = its
    info[3] = nint
    return ok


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
        ws = np.zeros(10)
        for b in range(lo, hi):
            ok = ms_forward(m0, Ps[b], F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws)
            if not ok:
                m0[:] = 0.0
                ws[0] = 0.0
                ok = ms_forward(m0, Ps[b], F, M, geos, gfzs, gls, elaws, gofs, N, tol, max_iter, ends, info, ws)
            for j in range(3):
                tips[b, j] = ends[S - 1, j]
                m0s[b, j] = m0[j]
            for q in range(9):
                Rs[b, q] = ends[S - 1, 3 + q]
            conv[b] = ok
            if not ok:
                m0[:] = 0.0


_KERNELS = (_rt, _base_forces, _at_base, _report, _ramped, _segment_inputs, _to_base, _to_local, chain, _scale,
            _m0_seeds, _newton, _broyden, ms_forward, _twist, _tangent_pass, ms_compliance, ms_jacobian, ms_centreline,
            ms_forward_batch)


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
