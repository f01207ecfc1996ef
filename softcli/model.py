"""RobotModel: the friendly face of softcli.core (bar and grams at the edge, SI inside).

It turns a validated RobotConfig into the packed arrays of the kernels, keeps the warm starts
along a trajectory, applies the static model effects of the config's `effects:` section and
returns plain result objects. Nothing here is on the hot path but a few array copies.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from time import perf_counter as _clock

import numpy as np

from .config import RobotConfig, load_robot_config
from .core.layout import GEO_STIFF_S, GEO_W_S, pack_elaw, pack_geo
from .effects import RobotParams, in_chain
from .errors import InputError
from .units import BAR

__all__ = ["ForwardResult", "InverseResult", "BatchResult", "RobotModel"]

_EYE3 = np.eye(3)
_EYE3.flags.writeable = False


@dataclass
class ForwardResult:
    """One forward solve. Positions in m, forces in N, moments in N m (base frame)."""

    pressures_bar: np.ndarray
    tip: np.ndarray
    rotation: np.ndarray
    bending_angle_deg: float
    base_force: np.ndarray
    base_moment: np.ndarray
    converged: bool
    residual: float
    iterations: int
    integrations: int
    compliance: np.ndarray | None = None
    centreline: np.ndarray | None = None
    end: np.ndarray | None = None  # p(L), the rod's end, where loads act (tip: the tracked point)

    def to_json(self) -> dict:
        out = {
            "tip": self.tip.tolist(),
            "rotation": self.rotation.tolist(),
            "bending_angle_deg": self.bending_angle_deg,
            "compliance": None if self.compliance is None else self.compliance.tolist(),
            "converged": self.converged,
            "residual": self.residual,
            "base_force": self.base_force.tolist(),
            "base_moment": self.base_moment.tolist(),
        }
        return out


@dataclass
class InverseResult:
    """One inverse solve: pressures for a tip target; `error_m` is the distance left."""

    pressures_bar: np.ndarray
    tip: np.ndarray
    rotation: np.ndarray
    error_m: float
    orientation_error_rad: float
    converged: bool
    iterations: int
    at_bounds: list = field(default_factory=list)

    def to_json(self) -> dict:
        return {
            "pressures_bar": self.pressures_bar.tolist(),
            "tip": self.tip.tolist(),
            "error_m": self.error_m,
            "converged": self.converged,
            "orientation_error_rad": self.orientation_error_rad,
            "iterations": self.iterations,
        }


@dataclass
class BatchResult:
    tips: np.ndarray  # (B, 3)
    rotations: np.ndarray  # (B, 3, 3)
    converged: np.ndarray  # (B,) bool


def _section(cfg: RobotConfig, rotation_deg: float = 0.0):
    """Cross-section of docs/model.md: area, second moments about the axis, chamber fluid loads."""
    R = cfg.robot.outer_radius_m
    rl = cfg.robot.lumen_radius_m
    A = math.pi * (R**2 - rl**2)
    Ixx = Iyy = math.pi / 4 * (R**4 - rl**4)
    layout = cfg.chamber_layout()
    G = len(layout)
    gfz = np.zeros(G)
    gl = np.zeros((G, 3))
    c, s = math.cos(math.radians(rotation_deg)), math.sin(math.radians(rotation_deg))
    for g, chambers in enumerate(layout):
        for x0, y0, rc in chambers:
            x, y = c * x0 - s * y0, s * x0 + c * y0
            Ac = math.pi * rc**2
            A -= Ac
            Ixx -= math.pi * rc**4 / 4 + Ac * y**2
            Iyy -= math.pi * rc**4 / 4 + Ac * x**2
            gfz[g] += Ac
            gl[g] += Ac * np.array([y, -x, 0.0])  # A_c (r_k x e3)
    return A, Ixx, Iyy, gfz, gl



def plain_floats(values) -> list:
    """Pressures (or any 1-D numbers) as a list of plain floats, for the models' plain-float checks:
    on the hot path these cost less than one numpy reduction. A list or tuple of numbers is read as
    numpy would read it; anything else (None, nested) goes numpy's way and fails there."""
    if isinstance(values, np.ndarray) and values.ndim == 1:
        return values.tolist()
    if isinstance(values, (list, tuple)):
        try:
            return [float(x) for x in values]
        except (TypeError, ValueError):
            pass
    return np.array(values, dtype=float).ravel().tolist()

class RobotModel:
    """Quasi-static Cosserat model of one robot config, with warm starts.

    `forward` and `inverse` remember their last solution and start from it (pass warm=False for
    a cold, zero-guess solve), which is what makes trajectories and control loops fast.
    """

    def __init__(self, cfg: RobotConfig | None = None, steps: int | None = None):
        self.cfg = cfg if cfg is not None else load_robot_config(None)
        self.steps = int(steps if steps is not None else self.cfg.solver.steps)
        self.tol = float(self.cfg.solver.tol)
        self.max_iter = int(self.cfg.solver.max_iter)
        self.pressure_max_bar = float(self.cfg.robot.pressure_max_bar)
        self._pmax_eps = self.pressure_max_bar * (1 + 1e-12)
        self.length_m = float(self.cfg.robot.length_m)
        robot = self._packed_robot()
        for effect, params in in_chain(self.cfg.effects or {}, "static"):
            effect.apply_robot(params, robot)
        # the weights last, along the gravity the effects leave: the rod's into geo, the tip masses'
        # into the constant tip force (the tip_mass effect); hung loads read gravity_m_s2
        tip_force = robot.weights()
        self.robot = robot
        self.gravity_m_s2 = np.array(robot.gravity, float).reshape(3)  # the robot's one gravity vector
        self.geo, self.gfz, self.gl, self.elaw = robot.geo, robot.gfz, robot.gl, robot.elaw
        self._gain = float(robot.gain)
        self._F0 = np.array(tip_force, float)  # e.g. the tip_mass effect: a weight at the tip
        self.tip_offset_m = np.array(robot.tip_offset, float)  # the tracked point in the tip frame
        self._offset = bool(np.any(self.tip_offset_m != 0.0))
        self.n_groups = len(self.gfz)
        self._P = np.zeros(self.n_groups)  # forward's delivered pressures [Pa], refilled per call
        self._to_pa = BAR * self._gain  # commanded bar -> delivered Pa (regulator_gain effect)
        self._m0 = np.zeros(3)
        # the kernels' warm state (stored Jacobian, sensitivity dm0/dP, last P) and preallocated
        # scratch: the Python around a warm forward call builds no arrays but its results
        from .core.kernels import warm_size

        self._ws = np.zeros(int(warm_size(self.n_groups)))
        self._ws_cold = np.zeros_like(self._ws)
        self._m0_cold = np.zeros(3)
        self._m0_try = np.zeros(3)
        self._M0 = np.zeros(3)  # never written: the kernels only read F and M
        self._wL = self.geo[GEO_W_S] * self.length_m  # n(0) from the rod's weight
        self._F0_base = self._F0 + self._wL
        self._kernel_s = 0.0  # time inside the forward kernel of the last forward call [s]
        self._ik_P = np.zeros(self.n_groups)
        self._ik_m0 = np.zeros(3)
        self._yL = np.empty(15)
        self._C = np.zeros((6, 6))
        self._info = np.empty(6)
        self._no_nodes = np.zeros((0, 3))
        self._J = np.zeros((9, 3 + self.n_groups))
        self._J_mode = None  # the orientation weight and error metric the stored Jacobian belongs to
        self._ik_last = None  # (target, distance left) of the last inverse solve
        from .core import ensure_compiled

        ensure_compiled()
        from .core.kernels import forward as _kforward, inverse as _kinverse

        self._kforward = _kforward
        self._kinverse = _kinverse
        from .core.kernels import remember_ik

        self._remember_ik = remember_ik
        self._lo_bar = np.zeros(self.n_groups)
        self._hi_bar = np.full(self.n_groups, self.pressure_max_bar)
        self._lo_k = self._lo_bar * (BAR * self._gain)
        self._hi_k = self._hi_bar * (BAR * self._gain)
        self._eye3 = np.eye(3)
        # (writable on purpose: a read-only array is another numba type, compiled once more)

    def _packed_robot(self) -> RobotParams:
        """The config's robot in the solver core's units, before any effect (docs/model.md)."""
        rb = self.cfg.robot
        nu = rb.poisson_ratio
        s_sh = 1.0 if self.cfg.solver.shearable else 1e6
        s_ax = 1.0 if self.cfg.solver.extensible else 1e6
        g = np.asarray(rb.gravity_m_s2, dtype=float)

        def section(rotation_deg: float):
            A, Ixx, Iyy, gfz, gl = _section(self.cfg, rotation_deg)
            self.area_m2, self.Ixx, self.Iyy = A, Ixx, Iyy
            kse = [A / (2 * (1 + nu)) * s_sh, A / (2 * (1 + nu)) * s_sh, A * s_ax]
            return kse, [Ixx, Iyy, (Ixx + Iyy) / (2 * (1 + nu))], gfz, gl

        kse, kbt, gfz, gl = section(0.0)
        m = self.cfg.modulus
        const = m.law == "constant"
        elaw = pack_elaw(m.law, m.a_kpa or 0.0, m.b_kpa or 0.0, m.c or 0.0, m.d_per_bar or 0.0, m.delta_kpa,
                         (m.constant_kpa or 0.0) if const else 0.0, m.pressure)
        rho_a = rb.density_kg_m3 * self.area_m2
        geo = pack_geo(rb.length_m, kse, kbt, rho_a * g)  # the weight again by RobotParams.weights()
        return RobotParams(geo=geo, gfz=gfz, gl=gl, elaw=elaw, gravity=g, pressure_max_bar=self.pressure_max_bar,
                           e_kpa=m.e_kpa, section=section, mass_per_length_kg_m=rho_a)

    @classmethod
    def from_file(cls, path: str | Path | None = None, steps: int | None = None) -> "RobotModel":
        return cls(load_robot_config(path), steps=steps)

    # ---- edges: units and validation -------------------------------------------------------
    def pressures_pa(self, pressures_bar) -> np.ndarray:
        """Delivered pressures [Pa] of commanded ones [bar], validated (count, 0..p_max, finite)."""
        k = self._to_pa
        return np.array([x * k for x in self._bar_values(pressures_bar)])

    def _bar_values(self, pressures_bar) -> list:
        """Commanded pressures [bar] as a validated list of plain floats (count, 0..p_max, finite)."""
        vals = plain_floats(pressures_bar)
        if len(vals) != self.n_groups:
            raise InputError(
                f"pressures_bar = {vals}: this robot has {self.n_groups} pressure groups, "
                f"give {self.n_groups} values")
        for i, x in enumerate(vals):
            if not (0.0 <= x <= self._pmax_eps):  # NaN fails too
                raise InputError(
                    f"pressure p{i + 1} = {x:g} bar: allowed 0 to {self.pressure_max_bar:g} bar")
        return vals

    def _tip_load(self, tip_force, tip_moment):
        """(F, M) [N, N m] at p(L) with the effects' constant tip force; read-only when no load
        is given (shared arrays: the kernels never write them)."""
        if tip_force is None and tip_moment is None:
            return self._F0, self._M0
        F = np.zeros(3) if tip_force is None else np.array(tip_force, dtype=float).reshape(3)
        M = np.zeros(3) if tip_moment is None else np.array(tip_moment, dtype=float).reshape(3)
        if not (np.all(np.isfinite(F)) and np.all(np.isfinite(M))):
            raise InputError(f"tip load F = {F.tolist()} N, M = {M.tolist()} N m: must be finite")
        return F + self._F0, M

    def modulus_kpa(self, pressures_bar) -> float:
        from .core.kernels import modulus

        return modulus(self.pressures_pa(pressures_bar), self.elaw, np.empty(self.n_groups)) / 1e3

    # ---- forward -----------------------------------------------------------------------------
    def forward(self, pressures_bar, tip_force=None, tip_moment=None, *, warm: bool = True,
                compliance: bool = False, centreline: bool = False, node_forces=None) -> ForwardResult:
        """Tip pose, base wrench and (optionally) exact compliance and centreline at pressures.

        node_forces: (steps+1, 3) point forces [N] at the integration nodes s_k = k L / steps
        (contact with an obstacle, base frame); the compliance is then taken with them held fixed.
        """
        _forward = self._kforward
        vals = self._bar_values(pressures_bar)
        k = self._to_pa
        P = self._P  # (a buffer: nothing returned holds it)
        for i, x in enumerate(vals):
            P[i] = x * k
        F, M = self._tip_load(tip_force, tip_moment)
        if node_forces is None:
            Fn = self._no_nodes
        else:
            Fn = np.ascontiguousarray(node_forces, dtype=float)
            if Fn.shape != (self.steps + 1, 3) or not np.all(np.isfinite(Fn)):
                raise InputError(f"node_forces: need a finite ({self.steps + 1}, 3) array, got {Fn.shape}")
        if warm:  # the kernel leaves m0 as it was when it fails
            m0, ws = self._m0, self._ws
        else:
            m0, ws = self._m0_cold, self._ws_cold
            m0[:] = 0.0
            ws[:] = 0.0
        t0 = _clock()
        ok = _forward(P, F, M, Fn, m0, ws, self.geo, self.gfz, self.gl, self.elaw, self.steps, self.tol,
                      self.max_iter, compliance, self._yL, self._C, self._info)
        if not ok:  # a warm start far from the answer: one cold retry before saying no
            m0 = self._m0_cold
            m0[:] = 0.0
            ws[:] = 0.0
            ok = _forward(P, F, M, Fn, m0, ws, self.geo, self.gfz, self.gl, self.elaw, self.steps,
                          self.tol, self.max_iter, compliance, self._yL, self._C, self._info)
        self._kernel_s = _clock() - t0
        if ok and m0 is not self._m0:
            self._m0[:] = m0
            if ws is not self._ws:  # a cold solve's Jacobian and P serve the next warm one
                self._ws[:] = ws
        y = self._yL.copy()  # one copy; the result's arrays are views of it
        Rm = y[3:12].reshape(3, 3)
        end = y[0:3]
        C = self._C.copy() if (compliance and ok) else None
        if self._offset:
            tip = end + Rm @ self.tip_offset_m
            if C is not None:
                C = self.tracked_compliance(C, Rm)
        else:
            tip = end
        cl = None
        if centreline and ok:
            from .core.kernels import centreline as _centreline

            store = np.empty((self.steps + 1, 15))
            _centreline(m0, P, F, Fn, self.geo, self.gfz, self.gl, self.elaw, self.steps, store)
            cl = store
        if F is self._F0 and node_forces is None:
            base_force = self._F0_base.copy()
        else:
            base_force = F + self._wL + Fn.sum(axis=0)
        info = self._info.tolist()
        # positional, in ForwardResult's field order: a third of the keyword call's cost here
        return ForwardResult(
            np.array(vals), tip, Rm,  # pressures_bar, tip, rotation
            math.degrees(math.acos(max(-1.0, min(1.0, y.item(11))))),  # bending_angle_deg
            base_force, m0.copy(), bool(ok),  # base_force, base_moment, converged
            info[1], int(info[2]), int(info[3]),  # residual, iterations, integrations
            C, cl, end)  # compliance, centreline, end

    # ---- the tracked point (tip_offset) ----------------------------------------------------------
    def tracked_point(self, ends: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """The tracked point p(L) + R(L) offset of rod ends (..., 3) with rotations (..., 3, 3)."""
        if not self._offset:
            return ends
        return ends + rotations @ self.tip_offset_m

    def tracked_compliance(self, C: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Compliance from a wrench at p(L) to the twist of the tracked point p(L) + R o:
        dp_t = dp + dtheta x (R o), so the position rows gain -[R o]x times the rotation rows."""
        r = rotation @ self.tip_offset_m
        rx = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        out = C.copy()
        out[:3] -= rx @ C[3:]
        return out

    def solve_key(self) -> bytes:
        """What the statics of this model depend on (not the tracked point): equal keys, equal solves."""
        return b"".join(np.ascontiguousarray(a, float).tobytes() for a in (
            self.geo, self.gfz, self.gl, self.elaw, self._F0, [self._gain, self.steps, self.tol, self.max_iter]))

    # ---- compliance --------------------------------------------------------------------------
    @staticmethod
    def body_compliance(C: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Compliance in the tip frame: Ad^T C Ad with Ad = blockdiag(R, R).

        C is referred to the tip point already (a wrench at the tip, the twist of the tip), so
        the tip's adjoint reduces to the rotation; docs/model.md's Ad^T C Ad with the translation part
        would refer it to the base origin instead.
        """
        Ad = np.zeros((6, 6))
        Ad[:3, :3] = rotation
        Ad[3:, 3:] = rotation
        return Ad.T @ C @ Ad

    def integral_compliance(self, result: ForwardResult) -> np.ndarray:
        """The seed's approximation: C ~ int_0^L T(s) c0 T(s)^T ds (no geometric stiffness).

        T(s) carries a section's strain (v, u) to the tip twist: [[R, -r^ R], [0, R]] with
        r = p(L) - p(s). Named as an approximation: it ignores gravity, pressure and load
        stiffening, so it differs from the exact compliance away from the straight pose.
        """
        if result.centreline is None:
            result = self.forward(result.pressures_bar, warm=True, centreline=True)
        from .core.kernels import modulus

        E = modulus(result.pressures_bar * BAR * self._gain, self.elaw, np.empty(self.n_groups))
        c0 = 1.0 / (E * self.geo[GEO_STIFF_S])
        st = result.centreline
        pL = st[-1, 0:3]
        h = self.length_m / self.steps
        n = st.shape[0]
        if self.steps % 2 == 0:  # Simpson's rule: exact for the straight rod's cubic integrand
            wts = np.where(np.arange(n) % 2 == 1, 4.0, 2.0) * h / 3
            wts[0] = wts[-1] = h / 3
        else:
            wts = np.full(n, h)
            wts[0] = wts[-1] = h / 2
        C = np.zeros((6, 6))
        for i in range(st.shape[0]):
            R = st[i, 3:12].reshape(3, 3)
            r = pL - st[i, 0:3]
            rh = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
            T = np.zeros((6, 6))
            T[:3, :3] = R
            T[:3, 3:] = -rh @ R
            T[3:, 3:] = R
            C += wts[i] * (T * c0) @ T.T
        return C

    @staticmethod
    def ellipsoid(C: np.ndarray):
        """Translational compliance ellipsoid x^T C_ff^-1 x = 1: semi-axes [m/N]^0.5 and directions.

        Returns (lengths sorted descending, directions as columns). Lengths are sqrt of the
        eigenvalues of the symmetric part of C_ff.
        """
        Cff = 0.5 * (C[:3, :3] + C[:3, :3].T)
        w, V = np.linalg.eigh(Cff)
        order = np.argsort(w)[::-1]
        return np.sqrt(np.clip(w[order], 0.0, None)), V[:, order]

    # ---- inverse -----------------------------------------------------------------------------
    @staticmethod
    def _metric_root(metric) -> np.ndarray:
        """Sp with Sp^T Sp proportional to `metric` and smallest singular value 1 (identity if None)."""
        if metric is None:
            return _EYE3
        W = np.asarray(metric, dtype=float)
        if W.shape != (3, 3) or not np.all(np.isfinite(W)):
            raise InputError(f"metric: give a finite 3x3 matrix, not shape {W.shape}")
        lam, V = np.linalg.eigh(0.5 * (W + W.T))
        if lam[0] <= 1e-12 * max(1.0, abs(lam[-1])):
            raise InputError(f"metric: must be positive definite (eigenvalues {np.round(lam, 6).tolist()})")
        return (V * np.sqrt(lam / lam[0])) @ V.T

    def _inside_bounds(self, P, lo_k, hi_k):
        """P with the groups at a bound moved 0.01 bar inside, or None if none is at one."""
        at = (P <= lo_k + 1e-6) | (P >= hi_k - 1e-6)
        step = 1e3 * self._gain  # 0.01 bar in kernel units
        return np.where(at, np.clip(P, lo_k + step, hi_k - step), P) if at.any() else None

    def _metric_distance(self, Sp, tp) -> float:
        """|Sp (tip - tp)| of the last solve (the kernel's info holds it in metres)."""
        if Sp is _EYE3:
            return float(self._info[1])
        return float(np.linalg.norm(Sp @ (self._tracked_yL() - tp)))

    def _tracked_yL(self) -> np.ndarray:
        """The tracked point of the last solve's tip state."""
        y = self._yL
        return self.tracked_point(y[0:3].copy(), y[3:12].reshape(3, 3))

    def inverse(self, target_m, orientation=None, *, orientation_weight: float = 1.0,
                tip_force=None, tip_moment=None, warm: bool = True, guess_bar=None,
                pos_tol_m: float = 1e-8, bounds_bar=None, metric=None) -> InverseResult:
        """Pressures within bounds that put the tip at target_m (and near `orientation`).

        The tip is the tracked point (p(L) + R(L) offset with a tip_offset effect), as in `forward`.

        `metric` (3x3 symmetric positive definite, e.g. a stiffness [N/m]) decides only where an
        unreachable target ends: at the admissible tip nearest in e^T metric e instead of in metres.
        A reachable target is reached either way.

        Long because it is one sequence around a single kernel call and its two retries (a cold start
        when a warm one ends far off, a start inside the bounds when one stops on a bound), which share
        the converted target, bounds, metric and warm-start state.
        """
        _inverse = self._kinverse
        tl = target_m.tolist() if isinstance(target_m, np.ndarray) else None
        if not (type(tl) is list and len(tl) == 3 and all(type(x) is float for x in tl)):
            tl = np.asarray(target_m, dtype=float).reshape(-1).tolist()
        if len(tl) != 3 or not all(math.isfinite(x) for x in tl):
            raise InputError(f"target = {tl}: give three finite coordinates in metres")
        tp = np.array(tl)
        F, M = self._tip_load(tip_force, tip_moment)
        if bounds_bar is None:
            lo, hi = self._lo_bar, self._hi_bar
        else:
            lo = np.asarray(bounds_bar[0], dtype=float).reshape(self.n_groups)
            hi = np.asarray(bounds_bar[1], dtype=float).reshape(self.n_groups)
            if np.any(lo < 0) or np.any(hi > self.pressure_max_bar) or np.any(lo > hi):
                raise InputError(f"bounds_bar = {lo.tolist()}..{hi.tolist()}: must lie in "
                                 f"0..{self.pressure_max_bar:g} bar with lower <= upper")
        Sp = self._metric_root(metric)
        if orientation is None:
            tR, wR = self._eye3, 0.0
        else:
            tR, wR = np.asarray(orientation, dtype=float).reshape(3, 3), float(orientation_weight)
        to_k = BAR * self._gain  # the kernel works in delivered pressure
        if guess_bar is not None:
            P = np.asarray(guess_bar, dtype=float).reshape(self.n_groups) * to_k
            m0 = np.zeros(3)
        elif warm:
            P, m0 = self._ik_P * to_k, self._ik_m0.copy()
        else:
            P, m0 = np.full(self.n_groups, 0.1 * to_k), np.zeros(3)
        # the Jacobian hardly depends on a (changing) tip load: keep it across loads, not across
        # orientation weights or metrics (its rows are in their units)
        mode = (wR, None if Sp is _EYE3 else Sp.tobytes())
        have_J = bool(warm and guess_bar is None and self._J_mode == mode)
        if bounds_bar is None:
            lo_k, hi_k = self._lo_k, self._hi_k
        else:
            lo_k, hi_k = lo * (BAR * self._gain), hi * (BAR * self._gain)

        def solve(P, m0, have_J):  # P and m0: start on entry, answer on exit
            return _inverse(tp, Sp, tR, wR, P, m0, F, M, self._no_nodes, self.tip_offset_m, lo_k, hi_k, self.geo,
                            self.gfz, self.gl, self.elaw, self.steps, self.tol, self.max_iter * 4, pos_tol_m,
                            self._J, have_J, self._yL, self._info)

        ok = solve(P, m0, have_J)
        self._J_mode = mode
        # the distance the kernel minimised (in the metric) obeys the triangle inequality in it
        dist = self._metric_distance(Sp, tp)
        last = self._ik_last
        if ok or last is None or last[2] != mode[1]:
            bound = None
        elif Sp is _EYE3:
            bound = last[1] + math.dist(tl, last[0]) + 1e-4
        else:
            bound = last[1] + float(np.linalg.norm(Sp @ (tp - np.array(last[0])))) + 1e-4
        if not ok and (warm or guess_bar is not None) and (bound is None or dist > bound):
            # a warm start from far away (another load, a jump along the path) can end in a local
            # minimum: a cold start decides whether the target is really out of reach. Along an
            # unreachable path it is skipped while the distance obeys the triangle inequality
            # (d(t2) <= d(t1) + |t2 - t1|), so the nearest-admissible solve stays warm and fast.
            P, m0 = np.full(self.n_groups, 0.1 * BAR * self._gain), np.zeros(3)
            ok = solve(P, m0, False)
            dist = self._metric_distance(Sp, tp)
        # within a micrometre but stopped on a bound that the answer lies just inside of (e.g.
        # two groups at 1e-5 bar): start once more with those groups 0.01 bar inside
        inside = self._inside_bounds(P, lo_k, hi_k) if not ok and dist < 1e-6 else None
        if inside is not None:
            P = inside
            ok = solve(P, m0, False)
            dist = self._metric_distance(Sp, tp)
        P_cmd = np.empty(self.n_groups)
        self._ik_last = (tl, dist, mode[1])
        # commanded pressures; only equilibria become the next solves' warm starts (a forward
        # solve at these pressures then starts from this equilibrium with IK's dm(L)/dm0: one
        # integration without tangents confirms it)
        self._remember_ik(P, m0, self._J, 1.0 / (BAR * self._gain), lo, hi, self._info, P_cmd,
                          self._ik_P, self._ik_m0, self._m0, self._ws)
        y = self._yL.copy()
        Rm = y[3:12].reshape(3, 3)
        tip = self.tracked_point(y[0:3], Rm)
        oerr = 0.0
        if wR > 0:
            E = tR.T @ Rm
            oerr = float(np.linalg.norm(0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])))
        pl, lol, hil = P_cmd.tolist(), lo.tolist(), hi.tolist()
        at_b = [i for i in range(self.n_groups) if pl[i] <= lol[i] + 1e-9 or pl[i] >= hil[i] - 1e-9]
        return InverseResult(pressures_bar=P_cmd, tip=tip, rotation=Rm,
                             error_m=math.dist(tip.tolist(), tl), orientation_error_rad=oerr,
                             converged=bool(ok), iterations=int(self._info[3]), at_bounds=at_b)

    # ---- batch -------------------------------------------------------------------------------
    def forward_batch(self, pressures_bar, tip_force=None, tip_moment=None, chunks: int | None = None,
                      tracked: bool = True) -> BatchResult:
        """Forward solves of many pressure sets in parallel (numba prange over all cores).

        tracked: the tips are the tracked points (tip_offset); False: the rod's ends p(L)."""
        import numba

        from .core.kernels import forward_batch as _batch

        Pb = np.atleast_2d(np.asarray(pressures_bar, dtype=float))
        if Pb.shape[1] != self.n_groups:
            raise InputError(f"pressure sets have {Pb.shape[1]} columns; this robot has {self.n_groups} groups")
        for row in (0, int(np.argmax(Pb.max(axis=1))), int(np.argmin(Pb.min(axis=1)))):
            self.pressures_pa(Pb[row])  # validates the extremes with a clear message
        bad = ~np.isfinite(Pb) | (Pb < 0) | (Pb > self.pressure_max_bar + 1e-12)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise InputError(f"pressure set {r}, p{c + 1} = {Pb[r, c]:g} bar: allowed 0 to {self.pressure_max_bar:g} bar")
        F, M = self._tip_load(tip_force, tip_moment)
        B = Pb.shape[0]
        nch = int(chunks or max(1, min(B, 8 * numba.get_num_threads())))
        tips = np.empty((B, 3))
        Rs = np.empty((B, 9))
        m0s = np.empty((B, 3))
        conv = np.empty(B, dtype=np.bool_)
        _batch(np.ascontiguousarray(Pb * BAR * self._gain), F, M, self._no_nodes, self.geo, self.gfz, self.gl,
               self.elaw, self.steps, self.tol, self.max_iter, nch, self._neighbour_order(Pb), tips, Rs, m0s, conv)
        Rs = Rs.reshape(B, 3, 3)
        return BatchResult(tips=self.tracked_point(tips, Rs) if tracked else tips, rotations=Rs, converged=conv)

    def _neighbour_order(self, Pb: np.ndarray) -> np.ndarray:
        """A permutation of the rows that visits neighbouring pressure sets one after another
        (boustrophedon over a grid of about one set per cell), so that each solve of a batch
        warm-starts from a nearby one whatever order the sets came in."""
        B, G = Pb.shape
        q = max(1, int(round(B ** (1.0 / G))))
        span = max(self.pressure_max_bar, 1e-12)
        bins = np.minimum((Pb * (q / span)).astype(np.int64), q - 1)
        lin = np.zeros(B, dtype=np.int64)
        for d in range(G):
            idx = bins[:, d]
            idx = np.where(lin % 2 == 1, q - 1 - idx, idx)
            lin = lin * q + idx
        return np.argsort(lin, kind="stable")

    @property
    def last_ik_pressures_bar(self) -> np.ndarray:
        """The pressures [bar] of the last inverse solve (the warm start of the next one)."""
        return self._ik_P.copy()

    def reset(self) -> None:
        """Forget the warm starts (next solves start from zero)."""
        self._m0[:] = 0.0
        self._ws[:] = 0.0
        self._ik_P[:] = 0.0
        self._ik_m0[:] = 0.0
        self._ik_last = None

