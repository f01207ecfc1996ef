"""Predicting summary evidence: each reported number's experiment simulated at steady state.

The thesis's experiments were commanded by its own model (the *commanding* model: the nominal
robot config with the entry's E(p) law and offset) and carried out by the real robot (the
*candidate*: any robot config, effects included). So every prediction runs the commanding
model's IK or controller and applies its pressures to the candidate:

compliance_slope     k = 0: the candidate's tip under each load at the entry's pressures; the slope
                     is the least-squares line through the unloaded point, sum(g d) / sum(g^2), of the
                     deflection d along the axis [mm] against the load g [grams].
                     k != 0: the steady state of the thesis's virtual-spring law (docs/model.md, seed law):
                     p* = p_r - C_ff K (p_m - p_r), P = IK(p*), with p_r the commanding model's tip at
                     the entry's pressures, C_ff and IK the commanding model's (no load known), p_m the
                     candidate's (measured) tip under the load. The fixed point is solved directly by
                     quasi-Newton steps with the Jacobian I + C_ff K S, S the candidate's response to
                     re-targeting the commanding IK (finite differences at p_r). A loop slow against the
                     robot settles there only if every eigenvalue of I + C_ff K S has a positive real
                     part; otherwise the prediction is NaN ("the loop runs away").
tracking_rmse        IK of every waypoint (warm along the path; an unreachable waypoint gets the nearest
                     admissible pressures, as the thesis's solver did), applied to the candidate; RMSE
                     of the measured tip against the waypoints [mm].
holding_rmse         the same under the entry's load, which the commanding model does not know; with
                     gains, the seed law's steady state at every waypoint (p_r = the waypoint).
bending_angle_error  mean |theta_commanding - theta_candidate| over one group (single) or two groups
                     at equal pressure (dual), every group or pair, at step_bar .. pressures_max_bar.

The candidate's sensor effects (softcli.effects' sensor chain: frame_rotation, sensor_scale,
sensor_offset) act on every measured tip; its static effects are the robot model's own, its one
gravity vector included (mount_tilt turns it): every known weight, in compliance and holding
entries alike, is weighed along it as the rig weighs it (rig.base.Load). Dynamic effects do not
change a steady state.
"""
from __future__ import annotations

import copy
import json
import math
from collections import OrderedDict

import numpy as np

from ..config import load_robot_config, robot_config_from_dict
from .. import effects as fx
from ..errors import InputError
from ..model import RobotModel
from ..rig.base import Load

__all__ = ["Simulator", "commanding_config"]

_AXES = {"x": 0, "y": 1, "z": 2}
FIXED_POINT_TOL_M = 1e-8
# IK that ends on a pressure bound stops within about a micrometre, so the fixed point's residual
# has that much noise; 20 um is < 0.1 % of the deflections the protocols measure (10-40 mm)
FIXED_POINT_ACCEPT_M = 2e-5


def _as_dict(cfg) -> dict:
    if cfg is None:
        return load_robot_config(None).to_dict()
    if hasattr(cfg, "to_dict"):
        return cfg.to_dict()
    return robot_config_from_dict(copy.deepcopy(dict(cfg))).to_dict()


def commanding_config(nominal: dict, entry) -> dict:
    """The robot config of the model that commanded the entry's experiment: the nominal one with the
    entry's E(p) law (if any) offset by delta_e_kpa (else the nominal law offset by it)."""
    d = copy.deepcopy(nominal)
    m = d["modulus"]
    if getattr(entry, "e_law", None) is not None:
        m.update(law="tanh", a_kpa=entry.e_law.a_kpa, b_kpa=entry.e_law.b_kpa, c=entry.e_law.c,
                 d_per_bar=entry.e_law.d_per_bar, delta_kpa=float(entry.delta_e_kpa))
    else:
        m["delta_kpa"] = float(m.get("delta_kpa", 0.0)) + float(getattr(entry, "delta_e_kpa", 0.0))
    return d


class _Candidate:
    """A candidate robot: its model (with its static effects) and the rest of its effects in the one
    order they act (softcli.effects.Pipeline; at steady state only the sensor's part changes a number)."""

    def __init__(self, cfg_dict: dict):
        cfg = robot_config_from_dict(cfg_dict, "candidate robot")
        self.model = RobotModel(cfg)
        self.effects = fx.Pipeline(cfg.effects)

    def measure(self, tips):
        return self.effects.measured(np.asarray(tips, float))[0]

    def true_point(self, measured):
        """The true tip of a measured one (the tracker undone)."""
        return self.effects.true_point(measured)

    def load(self, kind: str, grams: float, direction=(1.0, 0.0, 0.0), point_m=(0.0, 0.0, 0.0)):
        """tip -> force [N]: a known load weighed as the rig weighs it (rig.base.Load along this robot's
        one gravity vector: a hung weight hangs along it, a string pulls with the weight's size)."""
        L = Load(kind, grams=float(grams), direction=tuple(direction), point_m=tuple(point_m))
        g = self.model.gravity_m_s2
        return lambda tip: L.force(np.zeros(3) if tip is None else np.asarray(tip, float), 0.0, g)


def _key(d: dict) -> str:
    return json.dumps(d, sort_keys=True, default=float)


class Simulator:
    """Predicts entries on candidate robots. The commanding models and their IK pressures (which do
    not depend on the candidate) are built once and cached per entry."""

    def __init__(self, nominal=None):
        self.nominal = _as_dict(nominal)
        self._cmd_models: dict[str, RobotModel] = {}
        self._cache: dict[tuple, object] = {}
        self._cands: OrderedDict[str, _Candidate] = OrderedDict()

    # ---- models ------------------------------------------------------------------------------
    def commanding(self, entry) -> RobotModel:
        d = commanding_config(self.nominal, entry)
        k = _key(d["modulus"])
        if k not in self._cmd_models:
            self._cmd_models[k] = RobotModel(robot_config_from_dict(d, f"commanding model of {entry.id}"))
        return self._cmd_models[k]

    def candidate(self, robot) -> _Candidate:
        d = _as_dict(robot) if not isinstance(robot, dict) else robot
        k = _key(d)
        c = self._cands.get(k)
        if c is None:
            c = _Candidate(d)
            self._cands[k] = c
            while len(self._cands) > 8:
                self._cands.popitem(last=False)
        else:
            self._cands.move_to_end(k)
        return c

    # ---- dispatch ----------------------------------------------------------------------------
    def predict(self, entry, robot) -> float:
        """The entry's number (in its unit) on the candidate robot (config dict or RobotConfig)."""
        fn = {"compliance_slope": self._compliance, "tracking_rmse": self._tracking,
              "holding_rmse": self._holding, "bending_angle_error": self._bending}.get(entry.kind)
        if fn is None:
            raise InputError(f"evidence {entry.id!r}: kind {entry.kind} is context only; it cannot be predicted")
        return float(fn(entry, self.candidate(robot)))

    def predict_many(self, entries, robot) -> np.ndarray:
        return np.array([self.predict(e, robot) for e in entries])

    # ---- compliance --------------------------------------------------------------------------
    def _compliance(self, e, cand):
        a = _AXES[e.axis]
        direction = np.zeros(3)
        direction[a] = 1.0
        grams = np.array([0.0] + list(e.loads_g))
        # weighed as the rig weighs them: a hung weight along the candidate robot's one gravity
        # vector, a pulley's along its string (rig.base.Load)
        g_vec = cand.model.gravity_m_s2
        forces = [(Load("hanging", grams=g) if e.load == "hanging" else
                   Load("pulley", grams=g, direction=tuple(direction))).force(np.zeros(3), 0.0, g_vec)
                  for g in grams]
        P0 = np.asarray(e.pressures_bar, float)
        if e.gain_n_m == 0:
            m = cand.model
            m.reset()
            tips = np.array([m.forward(P0, tip_force=F).tip for F in forces])
            tips = cand.measure(tips)
        else:
            ctl = self.commanding(e)
            K = np.zeros((3, 3))
            K[a, a] = e.gain_n_m
            key = ("p_ref", e.id)
            if key not in self._cache:
                self._cache[key] = ctl.forward(P0, warm=False).tip.copy()
            p_r = self._cache[key]
            tips = _seed_steady(ctl, cand, [p_r] * len(forces), K, [lambda tip, F=F: F for F in forces])
            if tips is None:
                return math.nan
        d = (tips[1:, a] - tips[0, a]) * 1e3
        g = grams[1:]
        return float(np.dot(g, d) / np.dot(g, g))

    # ---- paths -------------------------------------------------------------------------------
    def _waypoints_and_pressures(self, e):
        key = ("ik", e.id)
        if key not in self._cache:
            from ..paths import make_path

            pts = make_path(e.path.args())
            ctl = self.commanding(e)
            ctl.reset()
            P = np.empty((len(pts), ctl.n_groups))
            for i, q in enumerate(pts):
                r = ctl.inverse(q)
                if not r.converged and r.error_m > 1e-3:  # a warm start may end badly: decide cold
                    r2 = ctl.inverse(q, warm=False)
                    r = r2 if r2.error_m < r.error_m else r
                P[i] = r.pressures_bar
            self._cache[key] = (pts, P)
        return self._cache[key]

    @staticmethod
    def _rmse_mm(tips, pts) -> float:
        return float(np.sqrt(np.mean(np.sum((tips - pts) ** 2, axis=1))) * 1e3)

    def _tracking(self, e, cand):
        pts, P = self._waypoints_and_pressures(e)
        tips = cand.measure(cand.model.forward_batch(P).tips)
        return self._rmse_mm(tips, pts)

    def _holding(self, e, cand):
        pts, P = self._waypoints_and_pressures(e)
        L = e.load
        # weighed as the rig weighs it: a hung weight along the candidate robot's one gravity vector
        if L.kind == "pulley_point":
            load_fn = cand.load("pulley_point", e.load_g, point_m=L.point_m)
        elif L.kind == "pulley":
            load_fn = cand.load("pulley", e.load_g, direction=L.direction)
        else:
            load_fn = cand.load("hanging", e.load_g)
        K = np.diag(np.asarray(e.gains_n_m, float))
        m = cand.model
        if not K.any():
            if L.kind != "pulley_point":
                tips = cand.measure(m.forward_batch(P, tip_force=load_fn(None)).tips)
                return self._rmse_mm(tips, pts)
            m.reset()
            tips = np.empty_like(pts)
            for i in range(len(pts)):
                tip = pts[i]
                for _ in range(4):  # the string's direction follows the tip
                    tip = m.forward(P[i], tip_force=load_fn(tip)).tip
                tips[i] = tip
            return self._rmse_mm(cand.measure(tips), pts)
        ctl = self.commanding(e)
        # the load acts on the true tip, which is measured through the tracker: undo that for the string
        tips = _seed_steady(ctl, cand, list(pts), K, [lambda meas: load_fn(cand.true_point(meas))] * len(pts))
        if tips is None:
            return math.nan
        return self._rmse_mm(tips, pts)

    # ---- bending -----------------------------------------------------------------------------
    def _bending_sets(self, e, G):
        ps = np.arange(1, int(round(e.pressures_max_bar / e.step_bar)) + 1) * e.step_bar
        ps = ps[ps <= e.pressures_max_bar + 1e-9]
        combos = [(g,) for g in range(G)] if e.actuation == "single" else [
            (i, j) for i in range(G) for j in range(i + 1, G)]
        sets = []
        for c in combos:
            for p in ps:
                v = np.zeros(G)
                v[list(c)] = p
                sets.append(v)
        return np.array(sets)

    @staticmethod
    def _angles(batch):
        return np.degrees(np.arccos(np.clip(batch.rotations[:, 2, 2], -1.0, 1.0)))

    def _bending(self, e, cand):
        key = ("bend", e.id)
        if key not in self._cache:
            ctl = self.commanding(e)
            sets = self._bending_sets(e, ctl.n_groups)
            self._cache[key] = (sets, self._angles(ctl.forward_batch(sets)))
        sets, th_model = self._cache[key]
        th_true = self._angles(cand.model.forward_batch(sets))
        return float(np.mean(np.abs(th_model - th_true)))


def _seed_steady(ctl: RobotModel, cand: _Candidate, refs, K, load_fns):
    """Measured tips at the seed law's fixed points, one per (reference, load) pair; None if unstable.

    load_fns[i](measured tip) -> the tip force [N] on the candidate (constant loads ignore the tip).
    """
    m = cand.model
    ctl.reset()
    m.reset()
    I3 = np.eye(3)

    def response(x, F):
        P = ctl.inverse(x).pressures_bar
        return P, cand.measure(m.forward(P, tip_force=F).tip)

    p0 = np.asarray(refs[0], float)
    F0 = load_fns[0](p0)
    P0, y0 = response(p0, F0)
    h = 1e-4
    S = np.empty((3, 3))
    for j in range(3):
        _, yj = response(p0 + h * I3[j], F0)
        S[:, j] = (yj - y0) / h
    C0 = ctl.forward(P0, compliance=True).compliance[:3, :3]
    J = I3 + C0 @ K @ S
    if np.linalg.eigvals(J).real.min() <= 0:
        return None
    out = np.empty((len(refs), 3))
    ctl.reset()
    x, prev = None, None

    def residual(x, ref, load_fn, pm):
        F = load_fn(pm)
        P = ctl.inverse(x).pressures_bar
        C = ctl.forward(P, compliance=True).compliance[:3, :3]
        pm = cand.measure(m.forward(P, tip_force=F).tip)
        return x - (ref - C @ K @ (pm - ref)), pm, C, P

    def jacobian(x, P, C, F, pm):
        # where IK stops on a pressure bound the response S loses those directions, and the Newton
        # step there becomes the full residual (the fixed point no longer depends on x that way)
        S = np.empty((3, 3))
        for j in range(3):
            _, yj = response(x + h * I3[j], F)
            S[:, j] = (yj - pm) / h
        ctl.inverse(x)  # back to the warm start at x
        return I3 + C @ K @ S

    for i, (ref, load_fn) in enumerate(zip(refs, load_fns)):
        ref = np.asarray(ref, float)
        x = ref.copy() if x is None else x + (ref - prev)
        prev = ref
        r, pm, C, P = residual(x, ref, load_fn, ref)
        nr = float(np.linalg.norm(r))
        Jx = J
        fresh = False
        step = 1.0
        for _ in range(40):
            if nr < FIXED_POINT_TOL_M or step < 1e-3:
                break
            try:
                dx = np.linalg.solve(Jx, r)
            except np.linalg.LinAlgError:
                dx = r
            x_try = x - step * dx
            r_try, pm_try, C_try, P_try = residual(x_try, ref, load_fn, pm)
            n_try = float(np.linalg.norm(r_try))
            if n_try < nr:
                x, r, pm, C, P, nr = x_try, r_try, pm_try, C_try, P_try, n_try
                step = min(1.0, 2.0 * step)
                fresh = False
            elif not fresh:
                ctl.inverse(x)
                Jx = jacobian(x, P, C, load_fn(pm), pm)
                fresh = True
                step = 1.0
            else:
                step *= 0.5
        if nr > FIXED_POINT_ACCEPT_M:  # no steady state found
            return None
        out[i] = pm
    return out
