"""Multi-segment robots (issue 24): config, forward statics, exact compliance at every segment end,
the redundant bounded inverse, the stiffness a pose can reach and a redundant compliance controller
on a quasi-static simulated plant. The physics and the joint conditions: docs/multisegment.md and
softcli/core/multiseg_kernels.py.

Groups are numbered across the robot: two segments of three groups are p1..p6, p1..p3 in segment 1
(at the base). Every result says which segment a group belongs to (`groups`).

    python -m softcli.multiseg control [--out data/multiseg/control.json]   # the controller's runs
    python -m softcli.multiseg table data/multiseg/control.json            # its table (markdown)
    python -m softcli.multiseg figure [--out docs/multiseg-stiffness.png]  # the reachable stiffness
    python -m softcli.multiseg ik CONFIG X_MM Y_MM Z_MM [--objective norm|change]  # exit 3: unreachable

Not yet integrated (docs/multisegment.md): the CLI's protocols, calibrate, diagnose, sweep, report,
the rigs and the emulators with 6 or 9 channels, and the static model effects.
"""
from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator

from .config import (Chambers, ConfigError, ConfigModel, Invalid, Length, Modulus, NonNegLength,
                     RobotConfig, Solver, Vec3, model_from_dict, number, read_yaml)
from .errors import InfeasibleError, InputError
from .model import plain_floats
from .units import BAR, G_ACC

__all__ = ["Segment", "MultiRobot", "MultiSegConfig", "load_multiseg_config", "multiseg_from_dict",
           "from_robot_config", "MultiForwardResult", "MultiInverseResult", "MultiSegModel", "OBJECTIVES",
           "achievable_compliance", "SimulatedPlant", "RedundantComplianceController", "run_control",
           "control_table", "bench_table", "stiffness_figure", "main"]

MAX_SEGMENTS = 8
_NO_VALUE = Invalid("").value  # an Invalid without a value to show
OBJECTIVES = ("norm", "change", "reference")  # the redundancy's secondary objectives; "norm" is the default
PATH_STEP_M = 5e-3  # a warm inverse whose target is this close to the last one follows its answer alone
STEP_TOL_BAR = 1e-6  # the numba inverse has converged when its last step is below this (and the tip within pos_tol_m)


# ----------------------------------------------------------------------------- config
class Segment(ConfigModel):
    """One segment: its own length, cross-section, density, chambers and E(p) law."""

    name: str | None = None
    length_m: NonNegLength = 0.115  # 0: a segment of no length (it changes nothing)
    outer_radius_m: Length = 0.0115
    lumen_radius_m: NonNegLength = 0.005
    density_kg_m3: number(gt=0, unit="kg/m^3") = 1070.0
    poisson_ratio: number(ge=0, le=0.5) = 0.5
    chambers: Chambers = Field(default_factory=Chambers)
    modulus: Modulus = Field(default_factory=Modulus)


class MultiRobot(ConfigModel):
    """What the segments share: the robot's one gravity and the groups' pressure range."""

    gravity_m_s2: Vec3 = Field(default_factory=lambda: [0.0, 0.0, G_ACC])
    pressure_max_bar: number(gt=0, le=10, unit="bar, gauge") = 2.0


class MultiSegConfig(ConfigModel):
    """A robot of segments in series, segment 1 at the clamped base."""

    robot: MultiRobot = Field(default_factory=MultiRobot)
    segments: Annotated[list[Segment], Field(min_length=1, max_length=MAX_SEGMENTS)]
    solver: Solver = Field(default_factory=Solver)  # steps: RK4 steps per segment
    effects: dict = Field(default_factory=dict)

    @field_validator("effects", mode="before")
    @classmethod
    def _no_effects(cls, v: Any) -> Any:
        if v:
            raise Invalid("the static model effects are not integrated for multi-segment robots yet "
                          "(docs/multisegment.md); leave it {} or leave it out")
        return {} if v is None else v

    @model_validator(mode="after")
    def _segments_valid(self) -> "MultiSegConfig":
        for i, seg in enumerate(self.segments):
            try:
                RobotConfig.model_validate(_segment_robot_dict(self, seg, length_m=seg.length_m or 1.0))
            except ValidationError as exc:
                raise _segment_invalid(i, exc.errors(include_url=False)[0]) from None
        return self

    def segment_config(self, i: int) -> RobotConfig:
        """Segment i as a single-segment RobotConfig (a zero length replaced by 1 m: the caller sets L)."""
        seg = self.segments[i]
        return RobotConfig.model_validate(_segment_robot_dict(self, seg, length_m=seg.length_m or 1.0))

    def group_labels(self) -> list[dict]:
        """Every group across the robot: {"name": "p4", "segment": 2, "angle_deg": ...}."""
        out = []
        for si, seg in enumerate(self.segments):
            for g in seg.chambers.groups:
                out.append({"name": f"p{len(out) + 1}", "segment": si + 1, "angle_deg": g.angle_deg})
        return out

    def to_dict(self) -> dict:
        return self.model_dump(mode="python")


def _segment_robot_dict(cfg: MultiSegConfig, seg: Segment, length_m: float) -> dict:
    return {"robot": {"length_m": length_m, "outer_radius_m": seg.outer_radius_m,
                      "lumen_radius_m": seg.lumen_radius_m, "density_kg_m3": seg.density_kg_m3,
                      "poisson_ratio": seg.poisson_ratio, "gravity_m_s2": list(cfg.robot.gravity_m_s2),
                      "pressure_max_bar": cfg.robot.pressure_max_bar},
            "chambers": seg.chambers.model_dump(mode="python"), "modulus": seg.modulus.model_dump(mode="python"),
            "solver": cfg.solver.model_dump(mode="python")}


def _segment_invalid(i: int, err: dict) -> Invalid:
    """A single-segment check's error as the multi-segment config's field segments[i]...."""
    cause = err.get("ctx", {}).get("error")
    if isinstance(cause, Invalid):
        loc, rule = tuple(err["loc"]) + cause.path, cause.rule
        value = cause.value if cause.path else err.get("input", _NO_VALUE)
    else:  # (the segment's own fields are checked before: only the model checks' Invalids come here)
        loc, value, rule = tuple(err["loc"]), err.get("input", _NO_VALUE), err["msg"]
    if loc and loc[0] == "robot":
        loc = loc[1:]
    rule = rule.replace("robot.lumen_radius_m", f"segments[{i}].lumen_radius_m").replace(
        "robot.outer_radius_m", f"segments[{i}].outer_radius_m")
    path = ("segments", i) + tuple(loc)
    return Invalid(rule, path) if value is _NO_VALUE else Invalid(rule, path, value)


def multiseg_from_dict(d: dict, source: str = "<dict>") -> MultiSegConfig:
    """A validated multi-segment config of a plain dict: `segments:` a list, or a single-segment
    robot config (robot/chambers/modulus/solver), which becomes a list of one segment."""
    if isinstance(d, dict) and "segments" not in d:
        return from_robot_config(model_from_dict(RobotConfig, d, source), source)
    return model_from_dict(MultiSegConfig, d, source)


def from_robot_config(cfg: RobotConfig, source: str = "<config>") -> MultiSegConfig:
    """The single-segment robot as a one-segment list (it gives the same answers)."""
    if cfg.effects:
        raise ConfigError(f"{source}: effects = {sorted(cfg.effects)}: the static model effects are not "
                          "integrated for multi-segment models yet (docs/multisegment.md)")
    rb = cfg.robot
    seg = {"length_m": rb.length_m, "outer_radius_m": rb.outer_radius_m, "lumen_radius_m": rb.lumen_radius_m,
           "density_kg_m3": rb.density_kg_m3, "poisson_ratio": rb.poisson_ratio,
           "chambers": cfg.chambers.model_dump(mode="python"), "modulus": cfg.modulus.model_dump(mode="python")}
    d = {"robot": {"gravity_m_s2": list(rb.gravity_m_s2), "pressure_max_bar": rb.pressure_max_bar},
         "segments": [seg], "solver": cfg.solver.model_dump(mode="python")}
    return model_from_dict(MultiSegConfig, d, source)


def load_multiseg_config(path: str | Path) -> MultiSegConfig:
    """A robot config file with `segments:` (or a single-segment one) as a MultiSegConfig."""
    data = read_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping with keys robot, segments, solver")
    return multiseg_from_dict(data, str(path))


# ----------------------------------------------------------------------------- results
@dataclass
class MultiForwardResult:
    """One forward solve; positions m, forces N, moments N m, base frame."""

    pressures_bar: np.ndarray
    tip: np.ndarray
    rotation: np.ndarray
    ends: np.ndarray            # (S, 3) every segment's end, the last the tip
    end_rotations: np.ndarray   # (S, 3, 3)
    base_moment: np.ndarray
    converged: bool
    residual: float
    iterations: int
    groups: list
    compliance: np.ndarray | None = None        # (6, 6) at the tip
    end_compliances: np.ndarray | None = None   # (S, 6, 6) at each segment's end (wrench there -> twist there)
    compliance_full: np.ndarray | None = None   # (6S, 6S) block (l, k): wrench at end k -> twist of end l

    @property
    def bending_angle_deg(self) -> float:
        return math.degrees(math.acos(max(-1.0, min(1.0, float(self.rotation[2, 2])))))

    def to_json(self) -> dict:
        out = {"pressures_bar": self.pressures_bar.tolist(), "groups": self.groups, "tip": self.tip.tolist(),
               "rotation": self.rotation.tolist(), "segment_ends": self.ends.tolist(),
               "bending_angle_deg": self.bending_angle_deg, "converged": self.converged, "residual": self.residual}
        if self.end_compliances is not None:
            out["compliance"] = self.compliance.tolist()
            out["segment_end_compliances"] = self.end_compliances.tolist()
        return out


@dataclass
class MultiInverseResult:
    """One redundant inverse solve. `reachable` False: the nearest admissible tip, flagged."""

    pressures_bar: np.ndarray  # p1..pG [bar], groups numbered across the robot
    tip: np.ndarray            # the tip reached [m]
    error_m: float             # its distance from the target
    converged: bool            # = reachable
    reachable: bool
    objective: str             # the secondary objective: "norm", "change" or "reference"
    objective_value: float     # its value at the answer [bar^2]
    iterations: int            # integrations (numba path) or Jacobians (scipy path) of the answer's start
    groups: list
    at_bounds: list = field(default_factory=list)  # indices of the groups at a bound

    def to_json(self) -> dict:
        return {"pressures_bar": self.pressures_bar.tolist(), "groups": self.groups, "tip": self.tip.tolist(),
                "error_m": self.error_m, "converged": self.converged, "reachable": self.reachable,
                "objective": self.objective, "objective_value": self.objective_value,
                "at_bounds": [self.groups[i]["name"] for i in self.at_bounds]}


# ----------------------------------------------------------------------------- the model
class MultiSegModel:
    """Quasi-static Cosserat model of a robot of segments in series, with warm starts.

    Each segment is packed exactly as RobotModel packs a single-segment robot (the same section,
    the same E(p) slots), so a one-segment robot gives RobotModel's answers.
    """

    def __init__(self, cfg: MultiSegConfig | RobotConfig | None = None, steps: int | None = None):
        from .core import ensure_compiled
        from .core.layout import GEO_L, GEO_SIZE, ELAW_SIZE
        from .model import RobotModel

        if cfg is None:
            cfg = RobotConfig()
        if isinstance(cfg, RobotConfig):
            cfg = from_robot_config(cfg)
        self.cfg = cfg
        self.steps = int(steps if steps is not None else cfg.solver.steps)
        self.tol = float(cfg.solver.tol)
        self.max_iter = int(cfg.solver.max_iter)
        self.pressure_max_bar = float(cfg.robot.pressure_max_bar)
        S = len(cfg.segments)
        self.n_segments = S
        geos, gfz, gl, elaws, gofs = np.zeros((S, GEO_SIZE)), [], [], np.zeros((S, ELAW_SIZE)), [0]
        self.segment_models = []
        for i, seg in enumerate(cfg.segments):
            m = RobotModel(cfg.segment_config(i), steps=self.steps)
            self.segment_models.append(m)
            geos[i] = m.geo
            geos[i, GEO_L] = seg.length_m
            elaws[i] = m.elaw
            gfz.extend(m.gfz.tolist())
            gl.extend(m.gl.tolist())
            gofs.append(gofs[-1] + m.n_groups)
        self.geos = np.ascontiguousarray(geos)
        self.gfzs = np.array(gfz, dtype=float)
        self.gls = np.array(gl, dtype=float).reshape(-1, 3)
        self.elaws = np.ascontiguousarray(elaws)
        self.gofs = np.array(gofs, dtype=np.int64)
        self.n_groups = int(self.gofs[-1])
        self.groups = cfg.group_labels()
        self.segment_of_group = np.array([g["segment"] for g in self.groups], dtype=int)
        self.lengths_m = np.array([s.length_m for s in cfg.segments])
        self.length_m = float(self.lengths_m.sum())
        self._m0 = np.zeros(3)
        from .core.multiseg_kernels import ws_size

        self._ws = np.zeros(ws_size(self.n_groups))  # the kernels' warm state (ms_forward's docstring)
        self._P = np.empty(self.n_groups)  # buffers: nothing returned holds them
        self._F0, self._M0 = np.zeros((S, 3)), np.zeros((S, 3))  # no load (the kernels never write them)
        self._pmax_eps = self.pressure_max_bar * (1 + 1e-12)
        self._ends = np.empty((S, 15))
        self._info = np.empty(4)
        self._ik_P = None  # the last inverse solution [bar]: the warm start and "change"'s reference
        self._ik_m0 = np.zeros(3)  # its base moment, its target and the kernel's Hessian estimate (ms_inverse)
        self._ik_t = None
        self._ik_hs = None
        ensure_compiled(multiseg=True)
        from .core import multiseg_kernels as mk

        self._k = mk

    # ---- edges ---------------------------------------------------------------------------
    def pressures_pa(self, pressures_bar) -> np.ndarray:
        return np.array(self._bar_values(pressures_bar)) * BAR

    def _bar_values(self, pressures_bar) -> list:
        """Pressures [bar] as a validated list of plain floats (count, 0..p_max, finite): plain-float
        checks, as RobotModel's (model.plain_floats)."""
        vals = plain_floats(pressures_bar)
        if len(vals) != self.n_groups:
            names = ", ".join(f"{g['name']} (segment {g['segment']})" for g in self.groups)
            raise InputError(f"pressures_bar = {vals}: this robot has {self.n_groups} pressure groups "
                             f"({names}), give {self.n_groups} values")
        pmax = self._pmax_eps
        for i, x in enumerate(vals):
            if not (0.0 <= x <= pmax):  # NaN fails too
                g = self.groups[i]
                raise InputError(f"pressure {g['name']} (segment {g['segment']}) = {x:g} bar: allowed 0 to "
                                 f"{self.pressure_max_bar:g} bar")
        return vals

    def _loads(self, tip_force=None, tip_moment=None, end_forces=None, end_moments=None):
        """(F, M) of the kernels: (S, 3) point forces and moments at the segment ends (shared zero
        arrays when there is no load: the kernels never write them)."""
        if tip_force is None and tip_moment is None and end_forces is None and end_moments is None:
            return self._F0, self._M0
        S = self.n_segments
        F = np.zeros((S, 3)) if end_forces is None else np.array(end_forces, dtype=float).reshape(S, 3)
        M = np.zeros((S, 3)) if end_moments is None else np.array(end_moments, dtype=float).reshape(S, 3)
        if tip_force is not None:
            F[-1] += np.asarray(tip_force, dtype=float).reshape(3)
        if tip_moment is not None:
            M[-1] += np.asarray(tip_moment, dtype=float).reshape(3)
        if not (np.all(np.isfinite(F)) and np.all(np.isfinite(M))):
            raise InputError(f"loads F = {F.tolist()} N, M = {M.tolist()} N m: must be finite")
        return F, M

    # ---- forward ---------------------------------------------------------------------------
    def _solve(self, P, F, M, warm=True):
        """Equilibrium at P [Pa]: (converged, m0); the state of every end in self._ends."""
        if warm:  # the kernel leaves m0 as it was when it fails
            m0 = self._m0
        else:
            m0 = np.zeros(3)
            self._ws[:] = 0.0  # (the stored Jacobian and trajectory too)
        ok = self._k.ms_forward(m0, P, F, M, self.geos, self.gfzs, self.gls, self.elaws, self.gofs, self.steps,
                                self.tol, self.max_iter, self._ends, self._info, self._ws)
        if not ok and warm:
            m0 = np.zeros(3)
            self._ws[:] = 0.0
            ok = self._k.ms_forward(m0, P, F, M, self.geos, self.gfzs, self.gls, self.elaws, self.gofs,
                                    self.steps, self.tol, self.max_iter, self._ends, self._info, self._ws)
        if ok and m0 is not self._m0:
            self._m0[:] = m0
        return ok, m0

    def forward(self, pressures_bar, tip_force=None, tip_moment=None, *, end_forces=None, end_moments=None,
                warm: bool = True, compliance: bool = False) -> MultiForwardResult:
        """Tip and segment-end poses (and optionally the exact compliance at every end) at pressures.

        end_forces/end_moments (S, 3): point loads at each segment's end (the last row: the tip)."""
        vals = self._bar_values(pressures_bar)
        P = self._P
        for i, x in enumerate(vals):
            P[i] = x * BAR
        F, M = self._loads(tip_force, tip_moment, end_forces, end_moments)
        ok, m0 = self._solve(P, F, M, warm)
        ends = self._ends.copy()  # one copy; the result's arrays are views of it
        S = self.n_segments
        C = Cs = Cfull = None
        if compliance and ok:
            Cfull = np.empty((6 * S, 6 * S))
            self._k.ms_compliance(m0, P, F, M, self.geos, self.gfzs, self.gls, self.elaws, self.gofs, self.steps,
                                  np.empty((S, 15)), Cfull)
            Cs = np.array([Cfull[6 * k:6 * k + 6, 6 * k:6 * k + 6] for k in range(S)])
            C = Cs[-1].copy()
        Rs = ends[:, 3:12].reshape(S, 3, 3)
        info = self._info.tolist()
        return MultiForwardResult(np.array(vals), ends[-1, 0:3], Rs[-1], ends[:, 0:3], Rs, m0.copy(), bool(ok),
                                  info[1], int(info[2]), self.groups, C, Cs, Cfull)

    def forward_batch(self, pressures_bar, tip_force=None, chunks: int | None = None):
        """Tips (B, 3), rotations (B, 3, 3) and converged flags (B,) of many pressure sets, over all cores."""
        import numba

        Pb = np.atleast_2d(np.asarray(pressures_bar, dtype=float))
        if Pb.shape[1] != self.n_groups:
            raise InputError(f"pressure sets have {Pb.shape[1]} columns; this robot has {self.n_groups} groups")
        bad = ~np.isfinite(Pb) | (Pb < 0) | (Pb > self.pressure_max_bar * (1 + 1e-12))
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise InputError(f"pressure set {r}, {self.groups[c]['name']} = {Pb[r, c]:g} bar: allowed 0 to "
                             f"{self.pressure_max_bar:g} bar")
        F, M = self._loads(tip_force)
        B = Pb.shape[0]
        nch = int(chunks or max(1, min(B, 4 * numba.get_num_threads())))
        tips, Rs, m0s, conv = np.empty((B, 3)), np.empty((B, 9)), np.empty((B, 3)), np.empty(B, dtype=np.bool_)
        self._k.ms_forward_batch(np.ascontiguousarray(Pb * BAR), F, M, self.geos, self.gfzs, self.gls, self.elaws,
                                 self.gofs, self.steps, self.tol, self.max_iter, nch, tips, Rs, m0s, conv)
        return tips, Rs.reshape(B, 3, 3), conv

    def centreline(self, result: MultiForwardResult, tip_force=None) -> np.ndarray:
        """Base-frame states (S*steps + 1, 15) along the whole robot at a forward result."""
        F, M = self._loads(tip_force)
        store = np.empty((self.n_segments * self.steps + 1, 15))
        self._k.ms_centreline(result.base_moment.copy(), result.pressures_bar * BAR, F, M, self.geos, self.gfzs,
                              self.gls, self.elaws, self.gofs, self.steps, store)
        return store

    def tip_jacobian(self, pressures_bar, tip_force=None, warm: bool = True):
        """(tip [m], J (6, G)): the exact tip twist per bar of each group at equilibrium (m0 following)."""
        P = self.pressures_pa(pressures_bar)
        F, M = self._loads(tip_force)
        ok, m0 = self._solve(P, F, M, warm)
        if not ok:
            raise InfeasibleError(f"pressures {np.round(P / BAR, 4).tolist()} bar: no equilibrium found")
        J = np.empty((6, self.n_groups))
        self._k.ms_jacobian(m0, P, F, M, self.geos, self.gfzs, self.gls, self.elaws, self.gofs, self.steps,
                            np.empty((self.n_segments, 15)), J)
        return self._ends[-1, 0:3].copy(), J * BAR

    def tip_compliance(self, pressures_bar, tip_force=None, warm: bool = True) -> np.ndarray:
        """The exact 6x6 tip compliance at pressures (base frame)."""
        return self.forward(pressures_bar, tip_force, warm=warm, compliance=True).compliance

    # ---- inverse ---------------------------------------------------------------------------
    def _objective(self, objective, reference_bar, weights):
        if objective not in OBJECTIVES:
            raise InputError(f"objective = {objective!r}: allowed {', '.join(OBJECTIVES)} (default norm)")
        G = self.n_groups
        w = np.ones(G) if weights is None else np.asarray(weights, dtype=float).reshape(G)
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise InputError(f"weights = {w.tolist()}: give {G} finite values > 0")
        if objective == "norm":
            ref = np.zeros(G)
        elif objective == "change":
            ref = np.zeros(G) if self._ik_P is None else self._ik_P.copy()
        else:
            if reference_bar is None:
                raise InputError("objective = 'reference': give reference_bar (one pressure per group)")
            ref = np.clip(np.asarray(reference_bar, dtype=float).reshape(G), 0.0, self.pressure_max_bar)
        return ref, w

    def _target_and_bounds(self, target_m, bounds_bar):
        t = np.array(target_m, dtype=float).reshape(-1)  # (copies: contiguous, as the kernels are compiled for)
        if t.size != 3 or not np.all(np.isfinite(t)):
            raise InputError(f"target = {t.tolist()}: give three finite coordinates in metres")
        G = self.n_groups
        lo, hi = np.zeros(G), np.full(G, self.pressure_max_bar)
        if bounds_bar is not None:
            lo = np.array(bounds_bar[0], dtype=float).reshape(G)
            hi = np.array(bounds_bar[1], dtype=float).reshape(G)
            if np.any(lo < 0) or np.any(hi > self.pressure_max_bar) or np.any(lo > hi):
                raise InputError(f"bounds_bar = {lo.tolist()}..{hi.tolist()}: must lie in 0..{self.pressure_max_bar:g} "
                                 "bar with lower <= upper")
        return t, lo, hi

    def inverse(self, target_m, *, objective: str = "norm", reference_bar=None, weights=None, tip_force=None,
                warm: bool = True, guess_bar=None, bounds_bar=None, pos_tol_m: float = 1e-8,
                extra=None, max_iter: int = 200, method: str = "numba") -> MultiInverseResult:
        """Pressures within bounds that put the tip at target_m, the redundancy resolved by the
        secondary objective: among all pressures that reach the target, the one that minimises
        sum_g w_g (p_g - r_g)^2 with r = 0 ("norm", the default: the least pressure), r = the last
        inverse solution ("change": the least change; zeros before the first) or r = reference_bar.

        An unreachable target ends at the nearest admissible tip (bounded least squares on the tip
        error), flagged reachable = False. method "numba" (the default): one kernel,
        multiseg_kernels.ms_inverse; "scipy": the same two stages in Python around scipy's BVLS and
        SLSQP (the bench's baseline). `extra` (f(P) -> (value, gradient), P in bar) adds a term to
        the objective (the stiffness controller uses it); it takes the scipy path.

        Starts: the warm start (the last reachable answer, or guess_bar); for "norm" also the cold
        start (a quarter of the range in every group), and the lower objective wins, so that the
        answer does not depend on where the last solve ended, except along a path: a warm solve
        whose target is within PATH_STEP_M of the last reachable one follows the last answer alone
        (the least-pressure solution moves continuously along a path; a jump, warm=False, guess_bar
        or reset() try the cold start again). If no start reaches the target, mid-range, low and
        high starts are tried."""
        if extra is not None or method == "scipy":
            return self._inverse_scipy(target_m, objective=objective, reference_bar=reference_bar, weights=weights,
                                       tip_force=tip_force, warm=warm, guess_bar=guess_bar, bounds_bar=bounds_bar,
                                       pos_tol_m=pos_tol_m, extra=extra, max_iter=max_iter)
        if method != "numba":
            raise InputError(f"method = {method!r}: allowed numba, scipy")
        t, lo, hi = self._target_and_bounds(target_m, bounds_bar)
        ref, w = (np.ascontiguousarray(a, dtype=float) for a in self._objective(objective, reference_bar, weights))
        F, M = self._loads(tip_force)
        G, S = self.n_groups, self.n_segments
        cold = lo + 0.25 * (hi - lo)
        zeros = np.zeros(3)
        path = bool(warm and guess_bar is None and self._ik_P is not None and self._ik_t is not None
                    and float(np.linalg.norm(t - self._ik_t)) <= PATH_STEP_M)
        if guess_bar is not None:
            x0, m0 = np.asarray(guess_bar, dtype=float).reshape(G), zeros
        elif warm and self._ik_P is not None:
            x0, m0 = self._ik_P, self._ik_m0
        else:
            x0, m0 = cold, zeros
        x0 = np.clip(x0, lo, hi)
        found, nearest = [], []

        def attempt(x, m, warm_h):
            P, m = np.array(x, dtype=float), np.array(m, dtype=float)
            hs = self._ik_hs.copy() if warm_h and self._ik_hs is not None else np.zeros(self._k.hs_size(G))
            ends, info = np.empty((S, 15)), np.empty(7)
            ok = self._k.ms_inverse(t, P, m, ref, w, lo, hi, F, M, self.geos, self.gfzs, self.gls, self.elaws,
                                    self.gofs, self.steps, self.tol, pos_tol_m, STEP_TOL_BAR, max_iter, True,
                                    not warm_h, hs, ends, info)
            (found if ok else nearest).append((float(info[4]), float(info[1]), P, m, ends, hs, int(info[5])))

        attempt(x0, m0, path)
        # the range's starts (a quarter, a half, a twentieth, three quarters of it in every group):
        # for "norm" off a path until one of them reaches the target, whether or not the first start
        # did (so that the answer does not depend on that start); otherwise only while none has
        independent = objective == "norm" and not path
        range_reached = bool(found) and np.abs(x0 - cold).max() <= 1e-12  # x0 is the first of them
        for frac in (0.25, 0.5, 0.05, 0.75):
            if (range_reached if independent else found):
                break
            start = lo + frac * (hi - lo)
            if np.abs(start - x0).max() <= 1e-12:
                continue  # (tried first)
            n_found = len(found)
            attempt(start, zeros, False)
            range_reached = len(found) > n_found
        fv, err, x, m, ends, hs, nint = (min(found, key=lambda c: (c[0], c[1])) if found
                                         else min(nearest, key=lambda c: c[1]))
        reachable = bool(found)
        if reachable:
            self._ik_P, self._ik_m0, self._ik_t, self._ik_hs = x.copy(), m.copy(), t.copy(), hs
            self._m0[:] = m  # the equilibrium at x: the next forward solve's warm start
            self._ws[:] = 0.0
        at_b = [i for i in range(G) if x[i] <= lo[i] + 1e-9 or x[i] >= hi[i] - 1e-9]
        return MultiInverseResult(x.copy(), ends[-1, 0:3].copy(), err, reachable, reachable, objective, fv, nint,
                                  self.groups, at_b)

    def _inverse_scipy(self, target_m, *, objective, reference_bar, weights, tip_force, warm, guess_bar, bounds_bar,
                       pos_tol_m, extra, max_iter) -> MultiInverseResult:
        """inverse's scipy path (BVLS to reach the target, then SLSQP on the secondary objective)."""
        from scipy.optimize import minimize

        t, lo, hi = self._target_and_bounds(target_m, bounds_bar)
        ref, w = self._objective(objective, reference_bar, weights)
        G = self.n_groups
        if guess_bar is not None:
            x0 = np.asarray(guess_bar, dtype=float).reshape(G)
        elif warm and self._ik_P is not None:
            x0 = self._ik_P.copy()
        else:
            x0 = lo + 0.25 * (hi - lo)
        x0 = np.clip(x0, lo, hi)
        cache: dict = {}
        counter = [0]

        def tipjac(x):
            key = x.tobytes()
            if key not in cache:
                counter[0] += 1
                if len(cache) > 64:
                    cache.clear()
                cache[key] = self.tip_jacobian(np.clip(x, lo, hi), tip_force)
            return cache[key]

        def fun(x):
            d = x - ref
            v, g = 0.5 * float(np.sum(w * d * d)), w * d
            if extra is not None:
                ev, eg = extra(x)
                v, g = v + ev, g + eg
            return v, g

        cons = {"type": "eq", "fun": lambda x: tipjac(x)[0] - t, "jac": lambda x: tipjac(x)[1][:3]}

        def secondary(x_start):
            r = minimize(fun, x_start, jac=True, method="SLSQP", bounds=list(zip(lo, hi)), constraints=[cons],
                         options={"ftol": 1e-10, "maxiter": max_iter})
            return self._polish(np.clip(r.x, lo, hi), t, lo, hi, tipjac)

        # 1. reach the target (bounded damped Gauss-Newton) from the start, and for "norm" also from
        # the cold start, so that the answer does not depend on where the last solve ended;
        # 2. from each point that reaches it, the secondary objective on the fibre (SLSQP); the lowest wins
        starts = [x0]
        cold = lo + 0.25 * (hi - lo)  # the cold start: a quarter of the range in every group
        if objective == "norm" and np.abs(x0 - cold).max() > 1e-12:
            starts.append(cold)
        found, nearest = [], []

        def attempt(start):
            z, e = self._reach(start, t, lo, hi, tipjac)
            nearest.append((e, z))
            if e < 1e-7:
                x = secondary(z)
                if float(np.linalg.norm(tipjac(x)[0] - t)) < pos_tol_m:
                    found.append((float(fun(x)[0]), x))

        for start in starts:
            attempt(start)
        # a start that ends on a bound away from the target: mid-range pressures, then a quarter and
        # three quarters of the range; the nearest admissible tip is the best of all when none reaches
        for frac in (0.5, 0.05, 0.75):
            if found:
                break
            attempt(lo + frac * (hi - lo))
        x = min(found, key=lambda c: c[0])[1] if found else min(nearest, key=lambda c: c[0])[1]
        err = float(np.linalg.norm(tipjac(x)[0] - t))
        reachable = err < pos_tol_m
        tip = tipjac(x)[0]
        if reachable:
            self._ik_P, self._ik_m0, self._ik_t, self._ik_hs = x.copy(), np.zeros(3), t.copy(), None
        at_b = [i for i in range(G) if x[i] <= lo[i] + 1e-9 or x[i] >= hi[i] - 1e-9]
        return MultiInverseResult(x.copy(), tip.copy(), err, bool(reachable), bool(reachable), objective,
                                  float(fun(x)[0]), counter[0], self.groups, at_b)

    def _reach(self, x, t, lo, hi, tipjac, iters: int = 60):
        """Bounded Levenberg-Marquardt on the tip error from x: each step minimises
        |J dx + e|^2 + lam |dx|^2 within the bounds (scipy's BVLS). Returns (x, |e| [m]): the target,
        or the nearest admissible tip the iteration reaches (a stationary point)."""
        from scipy.optimize import lsq_linear

        x = np.clip(np.asarray(x, float), lo, hi)
        tip, J = tipjac(x)
        e = tip - t
        err = float(np.linalg.norm(e))
        G = len(x)
        lam = 1e-2 * float(np.max(np.sum(J[:3] ** 2, axis=0)))  # Marquardt's start: short first steps
        for _ in range(iters):
            if err < 1e-11:
                break
            A = np.vstack([J[:3], math.sqrt(lam) * np.eye(G)])
            dx = lsq_linear(A, np.concatenate([-e, np.zeros(G)]), bounds=(lo - x, hi - x + 1e-300),
                            method="bvls").x
            xn = np.clip(x + dx, lo, hi)
            tip_n, J_n = tipjac(xn)
            en = float(np.linalg.norm(tip_n - t))
            if en < err:
                stalled = err - en < 1e-12 + 1e-9 * err
                x, J, e, err = xn, J_n, tip_n - t, en
                lam = max(lam * 0.2, 1e-14)
                if stalled and np.abs(dx).max() < 1e-9:
                    break
            else:
                lam *= 10.0
                if lam > 1e2:
                    break
        return x, err

    def _polish(self, x, t, lo, hi, tipjac, iters: int = 6):
        """Least-norm Gauss-Newton corrections onto the target (free groups only): the secondary
        solve's last step leaves the tip within its linearisation; this takes it to < 1e-10 m."""
        for _ in range(iters):
            tip, J = tipjac(x)
            e = tip - t
            if np.linalg.norm(e) < 1e-11:
                break
            free = (x > lo + 1e-12) & (x < hi - 1e-12)
            if free.sum() < 3:
                free = np.ones_like(free)
            Jf = J[:3, free]
            dx = np.zeros_like(x)
            dx[free] = -np.linalg.lstsq(Jf, e, rcond=None)[0]
            xn = np.clip(x + dx, lo, hi)
            if np.linalg.norm(tipjac(xn)[0] - t) >= np.linalg.norm(e):
                break
            x = xn
        return x

    def inverse_batch(self, targets_m, **kw) -> list[MultiInverseResult]:
        """Inverse solves of a sequence of targets, each warm-started from the last."""
        return [self.inverse(t, **kw) for t in np.atleast_2d(np.asarray(targets_m, dtype=float))]

    def reset(self) -> None:
        self._m0[:] = 0.0
        self._ws[:] = 0.0
        self._ik_P = None
        self._ik_t = None
        self._ik_hs = None


# ----------------------------------------------------------------------------- reachable stiffness
def _axis_compliance(model: MultiSegModel, P, axis) -> float:
    C = model.tip_compliance(P)
    a = np.asarray(axis, float)
    return float(a @ (0.5 * (C[:3, :3] + C[:3, :3].T)) @ a)


def _compliance_gradient(model: MultiSegModel, P, axis, h: float = 1e-4):
    """d(ln c_a)/dP [1/bar] at P by central differences of the exact compliance (the optimiser's
    gradient only: nothing it is checked against)."""
    c0 = _axis_compliance(model, P, axis)
    g = np.zeros(len(P))
    for i in range(len(P)):
        a, b = np.array(P, float), np.array(P, float)
        hi = min(h, model.pressure_max_bar - P[i])
        lo = min(h, P[i])
        a[i] += hi
        b[i] -= lo
        if hi + lo == 0:
            continue
        g[i] = (math.log(_axis_compliance(model, a, axis)) - math.log(_axis_compliance(model, b, axis))) / (hi + lo)
    return c0, g


def stiffness_inverse(model: MultiSegModel, target_m, axis, compliance_target, *, last_bar=None, weight=1e-3,
                      max_iter: int = 60):
    """Pressures that put the tip at target_m with the compliance along `axis` as near as the null
    space allows to compliance_target [m/N]: objective (ln c_a/c*)^2 + weight/2 |P - last|^2."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    ln_t = math.log(compliance_target)

    def extra(P):
        c, g = _compliance_gradient(model, P, a)
        e = math.log(c) - ln_t
        return e * e / weight, 2 * e * g / weight

    ref = last_bar if last_bar is not None else model._ik_P
    kw = {"objective": "reference", "reference_bar": ref} if ref is not None else {"objective": "norm"}
    return model.inverse(target_m, extra=extra, guess_bar=ref, max_iter=max_iter, **kw)


def achievable_compliance(model: MultiSegModel, target_m, axes=((1, 0, 0), (0, 1, 0)), samples: int = 12,
                          seed: int = 0) -> dict:
    """The compliances the pressure null space can reach with the tip held at target_m.

    Samples the fibre {P : tip(P) = target, 0 <= P <= p_max} by the inverse with random reference
    pressures (objective "reference"), and along each axis the extremes of a^T C_ff a on it (the
    stiffness inverse with a very small and a very large target). Returns the pressures and the
    translational compliances (3x3) of the samples and each axis's [min, max] [m/N]."""
    rng = np.random.default_rng(seed)
    G = model.n_groups
    out = {"target_m": list(map(float, target_m)), "groups": model.groups, "samples": [], "axes": []}
    model.reset()
    base = model.inverse(target_m, objective="norm")
    if not base.reachable:
        raise InfeasibleError(f"target {np.round(np.asarray(target_m) * 1e3, 2).tolist()} mm is out of reach")
    pts = [base.pressures_bar]
    for _ in range(samples):
        r = model.inverse(target_m, objective="reference", reference_bar=rng.uniform(0, model.pressure_max_bar, G),
                          guess_bar=base.pressures_bar)
        if r.reachable:
            pts.append(r.pressures_bar)
    for P in pts:
        C = model.tip_compliance(P)
        out["samples"].append({"pressures_bar": P.tolist(), "compliance_ff": (0.5 * (C[:3, :3] + C[:3, :3].T)).tolist()})
    for ax in axes:
        a = np.asarray(ax, float) / np.linalg.norm(ax)
        vals = [float(a @ np.array(s["compliance_ff"]) @ a) for s in out["samples"]]
        ext = []
        for goal, k in ((min(vals) * 0.2, int(np.argmin(vals))), (max(vals) * 5.0, int(np.argmax(vals)))):
            # from the sample that is already the stiffest (softest) along the axis
            r = stiffness_inverse(model, target_m, a, goal, last_bar=np.array(out["samples"][k]["pressures_bar"]))
            if r.reachable:
                ext.append((_axis_compliance(model, r.pressures_bar, a), r.pressures_bar.tolist()))
        lo = min([v for v, _ in ext] + vals)
        hi = max([v for v, _ in ext] + vals)
        out["axes"].append({"axis": a.tolist(), "min_m_n": lo, "max_m_n": hi,
                            "least_norm_m_n": vals[0], "extremes": ext})
    return out


# ----------------------------------------------------------------------------- plant and controller
class SimulatedPlant:
    """A minimal quasi-static two-segment rig: a 'true' robot (the model's config with a hidden
    modulus error per segment) that settles instantly, and a tracker with white noise per axis."""

    def __init__(self, cfg: MultiSegConfig, delta_kpa=(8.0, -6.0), noise_mm: float = 0.3, seed: int = 0):
        d = cfg.to_dict()
        for i, seg in enumerate(d["segments"]):
            seg["modulus"]["delta_kpa"] = seg["modulus"]["delta_kpa"] + float(delta_kpa[i % len(delta_kpa)])
        self.true = MultiSegModel(multiseg_from_dict(d, "<plant>"))
        self.noise_m = noise_mm * 1e-3
        self.rng = np.random.default_rng(seed)
        self.frames = 0

    def true_tip(self, P_bar, force=None) -> np.ndarray:
        r = self.true.forward(P_bar, tip_force=force)
        if not r.converged:
            raise InfeasibleError("the simulated robot found no equilibrium")
        return r.tip

    def measure(self, P_bar, force=None, frames: int = 40) -> np.ndarray:
        """The mean of `frames` tracked tips at pressures P_bar under a tip force [N]."""
        tip = self.true_tip(P_bar, force)
        self.frames += frames
        return tip + self.rng.normal(0.0, self.noise_m, (frames, 3)).mean(axis=0)


class RedundantComplianceController:
    """Holds the tip at a target while the compliance along one axis follows a target, with the
    redundancy of the pressures (quasi-static; one tick = command, settle, measure).

    Per tick: P = stiffness_inverse(target - b, axis, c*/sigma) on the model, then the plant is
    measured at P (the tip, and the deflection under +-dF along the axis, pressures held). The tip
    offset b is the measured tip less the model's, the compliance ratio sigma the measured axis
    compliance over the model's: what the model gets wrong, learnt from what the loop measures."""

    def __init__(self, model: MultiSegModel, plant: SimulatedPlant, probe_n: float = 0.005, frames: int = 100):
        self.model, self.plant = model, plant
        self.probe_n, self.frames = probe_n, frames

    def measure_compliance(self, P, axis, frames=None) -> float:
        a = np.asarray(axis, float)
        f = frames or self.frames
        yp = self.plant.measure(P, self.probe_n * a, f)
        ym = self.plant.measure(P, -self.probe_n * a, f)
        return float(a @ (yp - ym) / (2 * self.probe_n))

    def hold(self, target_m, axis, k_target_n_m: float, ticks: int = 5, start_bar=None) -> dict:
        """Hold the tip at target_m with the compliance along axis at 1/k_target_n_m; the first
        tick's inverse starts from start_bar (e.g. the reachable set's sample nearest the target)."""
        a = np.asarray(axis, float) / np.linalg.norm(axis)
        t = np.asarray(target_m, float)
        c_star = 1.0 / k_target_n_m
        b = np.zeros(3)
        sigma = 1.0
        P = None if start_bar is None else np.asarray(start_bar, float)
        history = []
        for _ in range(ticks):
            r = stiffness_inverse(self.model, t - b, a, c_star / sigma, last_bar=P)
            P = r.pressures_bar
            y = self.plant.measure(P, None, self.frames)
            c_meas = self.measure_compliance(P, a)
            c_mod = _axis_compliance(self.model, P, a)
            b = y - self.model.forward(P).tip
            sigma = c_meas / c_mod
            history.append({"pressures_bar": P.tolist(), "tip_error_mm": float(np.linalg.norm(y - t) * 1e3),
                            "compliance_m_n": c_meas})
        y = self.plant.measure(P, None, 4 * self.frames)
        c_meas = self.measure_compliance(P, a, 4 * self.frames)
        true_c = _axis_compliance(self.plant.true, P, a)  # the plant's exact (tangent) compliance
        return {"target_mm": (t * 1e3).tolist(), "axis": a.tolist(), "k_target_n_m": k_target_n_m,
                "pressures_bar": P.tolist(), "groups": self.model.groups,
                "tip_error_measured_mm": float(np.linalg.norm(y - t) * 1e3),
                "tip_error_true_mm": float(np.linalg.norm(self.plant.true_tip(P) - t) * 1e3),
                "compliance_measured_m_n": c_meas, "compliance_true_m_n": true_c,
                "stiffness_measured_n_m": 1.0 / c_meas,
                "compliance_error_pct": 100.0 * (c_meas * k_target_n_m - 1.0),
                "ticks": history}


CONTROL_POSES_BAR = ((0.4, 0.0, 0.0, 0.0, 0.4, 0.0), (0.3, 0.3, 0.0, 0.5, 0.0, 0.0), (0.0, 0.0, 0.5, 0.0, 0.0, 0.6))
CONTROL_AXES = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
TABLE_LIMITS = {"tip_mm": 1.0, "compliance_pct": 15.0}


def run_control(config_path="configs/robot-2seg.yaml", seed: int = 0, target_fraction: float = 0.15) -> dict:
    """The acceptance runs: three poses (the model's tips at CONTROL_POSES_BAR) x two axes. At each,
    the target stiffness is 1/c* with c* at `target_fraction` of the way from the least to the most
    compliance the null space reaches along the axis (on the model)."""
    cfg = load_multiseg_config(config_path)
    model = MultiSegModel(cfg)
    plant = SimulatedPlant(cfg, seed=seed)
    ctl = RedundantComplianceController(model, plant)
    rows = []
    for P in CONTROL_POSES_BAR:
        target = model.forward(P, warm=False).tip
        reach = achievable_compliance(model, target, CONTROL_AXES, samples=6, seed=seed)
        for ax in reach["axes"]:
            c_star = ax["min_m_n"] + target_fraction * (ax["max_m_n"] - ax["min_m_n"])
            a = np.asarray(ax["axis"])
            near = min(reach["samples"] + [{"pressures_bar": P_} for _, P_ in ax["extremes"]],
                       key=lambda s_: abs(_axis_compliance(model, s_["pressures_bar"], a) - c_star))
            model.reset()
            row = ctl.hold(target, a, 1.0 / c_star, start_bar=near["pressures_bar"])
            row.update({"pose_bar": list(P), "reachable_compliance_m_n": [ax["min_m_n"], ax["max_m_n"]],
                        "least_norm_compliance_m_n": ax["least_norm_m_n"]})
            rows.append(row)
    return {"config": str(config_path), "seed": seed, "tracker_noise_mm": plant.noise_m * 1e3,
            "plant_delta_kpa": [8.0, -6.0], "probe_n": ctl.probe_n, "frames": ctl.frames, "limits": TABLE_LIMITS,
            "rows": rows}


def control_table(data: dict) -> str:
    """The markdown table of docs/multisegment.md from run_control's JSON."""
    names = {(1.0, 0.0, 0.0): "x", (0.0, 1.0, 0.0): "y"}
    lines = ["| pose (p1..p6 bar) | target tip [mm] | axis | reachable k [N/m] | k at least pressure [N/m] "
             "| k target [N/m] | k measured (true) [N/m] | compliance error | tip error measured / true [mm] "
             "| within limits |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in data["rows"]:
        ax = names.get(tuple(round(v, 6) for v in r["axis"]), str(r["axis"]))
        cmin, cmax = r["reachable_compliance_m_n"]
        ok = abs(r["compliance_error_pct"]) <= data["limits"]["compliance_pct"] and \
            r["tip_error_measured_mm"] <= data["limits"]["tip_mm"]
        lines.append(
            f"| {', '.join(f'{p:g}' for p in r['pose_bar'])} | {', '.join(f'{v:.1f}' for v in r['target_mm'])} | {ax} "
            f"| {1 / cmax:.2f}..{1 / cmin:.2f} | {1 / r['least_norm_compliance_m_n']:.2f} | {r['k_target_n_m']:.2f} "
            f"| {r['stiffness_measured_n_m']:.3f} ({1 / r['compliance_true_m_n']:.3f}) "
            f"| {r['compliance_error_pct']:+.1f} % | {r['tip_error_measured_mm']:.2f} / {r['tip_error_true_mm']:.2f} "
            f"| {'yes' if ok else 'NO'} |")
    return "\n".join(lines)


def bench_table(bench: dict) -> str:
    """The speed table of docs/multisegment.md from `softcli bench --json`'s multi-segment figures
    (softcli.bench.multiseg_figures): medians over runs [us], the spread over runs beside them."""
    sp = bench.get("ms_spread", {})

    def cell(k, fmt="{:.0f}", unit=" µs"):
        lo, hi = sp.get(k, [bench[k], bench[k]])
        return f"{fmt.format(bench[k])}{unit} ({fmt.format(lo)}..{fmt.format(hi)})"

    rows = [("warm forward, single-segment `RobotModel`", cell("ms_single_fk_us"), "", ""),
            ("warm forward, `MultiSegModel`, 1 segment", cell("ms_fk_1_us"), cell("ratio_ms_fk_1", "{:.2f}", ""), ""),
            ("warm forward, 2 segments", cell("ms_fk_2_us"), cell("ratio_ms_fk_2", "{:.2f}", ""), "ratio at most 1.2"),
            ("warm forward, 3 segments", cell("ms_fk_3_us"), cell("ratio_ms_fk_3", "{:.2f}", ""), "ratio at most 1.2"),
            ("warm inverse, 2 segments, least pressure", cell("ms_ik_2_us"), "", "at most 100 µs"),
            ("warm inverse, 2 segments, least change", cell("ms_ik_2_change_us"), "", ""),
            ("warm inverse, 3 segments, least pressure", cell("ms_ik_3_us"), "", ""),
            ("inverse, 2 segments, `warm=False`", cell("ms_ik_2_cold_us"), "", ""),
            ("warm inverse, 2 segments, `method=\"scipy\"`", cell("ms_ik_2_scipy_us"),
             f"{bench['ratio_ms_ik_2_scipy']:.1f}x the numba one's", ""),
            ("warm inverse, single-segment `RobotModel`, the same path's first segment", cell("ms_single_ik_us"),
             "", "")]
    lines = ["| solve | median (spread over runs) | ratio to the single-segment time over n | the issue's target |",
             "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- figure
def stiffness_figure(config_path="configs/robot-2seg.yaml", out="docs/multiseg-stiffness.png",
                     pose_bar=CONTROL_POSES_BAR[0], samples: int = 16):
    """The compliance the null space reaches at one held tip: the image of a unit force in the x-y and
    x-z planes (C_ff f for |f| = 1 N, an ellipse) for every sampled pressure set, the least-pressure
    one and the extremes along x and y drawn in colour; and the robot's shape for each of those."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model = MultiSegModel(load_multiseg_config(config_path))
    target = model.forward(pose_bar, warm=False).tip
    reach = achievable_compliance(model, target, CONTROL_AXES, samples=samples)
    drawn = [("sampled pressures", np.array(s["pressures_bar"]), dict(color="#BBBBBB", lw=0.6, ls="-"))
             for s in reach["samples"][1:]]
    colours = (("#E69F00", "--"), ("#009E73", ":"))
    for ax, (col, ls) in zip(reach["axes"], colours):
        name = "x" if ax["axis"][0] > 0.5 else "y"
        for (value, P), which in zip(sorted(ax["extremes"]), ("stiffest", "softest")):
            drawn.append((f"{which} along {name}", np.array(P), dict(color=col, lw=1.3, ls=ls if which == "softest" else "-")))
    drawn.append(("least pressure (default)", np.array(reach["samples"][0]["pressures_bar"]),
                  dict(color="#0072B2", lw=1.8, ls="-")))
    with plt.rc_context({"font.size": 8}):
        _draw_stiffness(plt, model, drawn, target, out)
    return reach


def _draw_stiffness(plt, model, drawn, target, out):
    """stiffness_figure's drawing: the ellipses of each pressure set, the shapes, one legend."""
    fig, axs = plt.subplots(1, 3, figsize=(7.2, 2.9), constrained_layout=True)
    th = np.linspace(0, 2 * np.pi, 200)
    f = np.vstack([np.cos(th), np.sin(th)])
    seen = set()
    for label, P, style in drawn:
        C = model.tip_compliance(P)[:3, :3] * 1e3  # mm/N
        kw = dict(style, label=None if label in seen else label)
        seen.add(label)
        for ax, (i, j) in zip(axs[:2], ((0, 1), (0, 2))):
            e = C[np.ix_([i, j], [i, j])] @ f
            ax.plot(e[0], e[1], **(kw if ax is axs[0] else style))
        cl = model.centreline(model.forward(P))
        axs[2].plot(cl[:, 0] * 1e3, cl[:, 2] * 1e3, **dict(style, label=None))
    for ax, (xl, yl) in zip(axs[:2], (("x", "y"), ("x", "z"))):
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{xl} per N [mm/N]")
        ax.set_ylabel(f"{yl} per N [mm/N]")
    axs[0].set_title("tip displacement per N, x-y", fontsize=8)
    axs[1].set_title("x-z", fontsize=8)
    axs[2].plot([target[0] * 1e3], [target[2] * 1e3], "k*", ms=7)
    axs[2].invert_yaxis()
    axs[2].set_aspect("equal", adjustable="datalim")
    axs[2].set_xlabel("x [mm]")
    axs[2].set_ylabel("z [mm] (down)")
    axs[2].set_title("one tip, other pressures", fontsize=8)
    fig.legend(loc="outside lower center", ncol=3, fontsize=8, frameon=False)
    fig.savefig(out, dpi=300)
    plt.close(fig)


# ----------------------------------------------------------------------------- command line
def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m softcli.multiseg", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("control", help="run the redundant controller's acceptance runs, write JSON")
    c.add_argument("--config", default="configs/robot-2seg.yaml")
    c.add_argument("--out", default="data/multiseg/control.json")
    c.add_argument("--seed", type=int, default=0)
    t = sub.add_parser("table", help="the markdown table of a control JSON")
    t.add_argument("json")
    f = sub.add_parser("figure", help="the reachable-stiffness figure")
    f.add_argument("--config", default="configs/robot-2seg.yaml")
    f.add_argument("--out", default="docs/multiseg-stiffness.png")
    k = sub.add_parser("ik", help="the redundant inverse of one target (exit 3: unreachable)")
    k.add_argument("config")
    k.add_argument("xyz_mm", nargs=3, type=float)
    k.add_argument("--objective", default="norm", choices=OBJECTIVES[:2])
    a = ap.parse_args(argv)
    try:
        if a.cmd == "control":
            data = run_control(a.config, a.seed)
            Path(a.out).parent.mkdir(parents=True, exist_ok=True)
            Path(a.out).write_text(json.dumps(data, indent=1) + "\n")
            print(control_table(data))
        elif a.cmd == "table":
            print(control_table(json.loads(Path(a.json).read_text())))
        elif a.cmd == "figure":
            reach = stiffness_figure(a.config, a.out)
            print(json.dumps({"axes": reach["axes"]}, indent=1))
        else:
            model = MultiSegModel(load_multiseg_config(a.config))
            r = model.inverse(np.array(a.xyz_mm) * 1e-3, objective=a.objective)
            print(json.dumps(r.to_json(), indent=1))
            if not r.reachable:
                print(f"softcli: target {a.xyz_mm} mm is out of reach: the nearest admissible tip is "
                      f"{r.error_m * 1e3:.3f} mm away (printed above)", file=sys.stderr)
                return 3
    except ConfigError as exc:
        print(f"softcli: {exc}", file=sys.stderr)
        return 2
    except (InputError, InfeasibleError) as exc:
        print(f"softcli: {exc}", file=sys.stderr)
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main())
