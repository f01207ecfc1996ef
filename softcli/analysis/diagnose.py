"""`softcli diagnose`: where model and measurement disagree, which effect is missing, and the gap shrink.

Input: any table in the measurement columns of docs/interfaces.md (a run's log.csv or points.csv, or a
file from anywhere) and the robot config. The steps:

1. **Residuals of the nominal model** (the config as it is) at every valid row, and where they live:
   which axis, which region of pressure space, early or late in each dwell, along or against the
   direction of motion (`localisation`).
2. **Noise floor** from the data itself: second differences of repeated samples within a dwell (or,
   without repeats, of the residual over neighbouring points equally spaced on a line in pressure
   space under one load, where a smooth model error enters only at second order), robust, per axis,
   with its standard error (an excess over the floor counts only beyond it).
3. **Candidates**: every effect of the vocabulary (softcli.effects), each fitted by
   scipy's least_squares over its parameters on top of the current model; every evaluation solves
   the statics of all rows with the batched solver (static effects), or filters the pressures /
   deflections along `t` first (actuation_lag, pressure_hysteresis, viscoelastic_creep, tried only
   when the data has time and dwells with several samples), or transforms the solved tips (sensor
   effects). In every round a family of one starting point is fitted only if the residual loads on
   its sensitivity (a score test, z >= SCREEN_Z); the others are listed as screened. Families
   that contain one another (group_gain and regulator_gain, group_rotation and chamber_rotation)
   never share a model.
4. **Held-out error**: the rows are split by condition (trajectory, bending sweep), or into
   contiguous blocks; each fold is refitted without its rows (Gauss-Newton steps from the full fit
   with its Jacobian) and predicts them.
5. **Selection**: the candidate with the largest held-out improvement is added when it is
   significant: improvement >= S_MIN noise variances per row, >= Z_MIN times what noise alone
   could give, a lower BIC, and >= EXPLAIN_MIN of the excess over the noise explained. Greedy:
   refit jointly, repeat (screening each candidate with the earlier effects held first), drop an
   earlier effect that the later ones make redundant. Candidates that the chosen one does not beat
   significantly are named in `ambiguous` (the measured tip orientation settles the tie when the
   data has it and clearly favours one; else the fewest parameters, then the registry's order).
   Without measured pressures a lag of the delivered pressure is not identifiable: it is not tried,
   and a candidate that moves the tips along the motion as a lag would is set aside, not named.
6. **What remains**: a score test of the final residual against every family not chosen (ranked,
   also when nothing is chosen); "partly explained" when the residual stays above the floor, with
   where it lives and the family or measurement most likely to explain it.

Nominal model + noise gives `verdict: none` and changes nothing.
"""
from __future__ import annotations

import copy
import hashlib
import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import effects as fx
from ..errors import InputError
from ..geometry import quat_to_rot
from ..serialize import plain

__all__ = ["Data", "load_measurements", "Evaluator", "Fit", "Fitter", "compare", "paired_z", "significant",
           "noise_floor", "make_folds", "localise", "Noise", "Round", "Diagnosis", "diagnose", "report_text", "S_MIN", "Z_MIN", "EXPLAIN_MIN"]

S_MIN = 0.1        # an effect must cut the held-out mean square error by >= 0.1 noise variances
Z_MIN = 4.0        # ... significantly (paired over dwells/points)
EXPLAIN_MIN = 0.2  # ... and explain >= 20 % of the excess over the noise (not nibble at something else)
MAX_FOLDS = 6
P_QUANTUM = 1e-4   # bar: measured pressures are solved on this grid (<= 0.005 mm at 100 mm/bar)
MAX_FIT_ROWS = 20000
HELDOUT = ("condition", "contiguous")
TRIPLET_BEND = 0.3  # noise floor without repeats: |P_c - 2 P_m + P_a| <= 0.3 x the step (equally spaced, on a line)
PARTIAL_EXCESS = math.sqrt(1.2**2 - 1)  # "partly explained": held-out RMSE after > 1.2 x the noise floor
SCREEN_Z = 2.0     # every round: a family of one starting point whose score test z at the model is below this is not fitted
CONFOUND_MIN = 0.8  # an effect whose change of the tips is >= 80 % a lag's (row order) is not named without measured pressures


# =============================================================================================
# the measurements
# =============================================================================================
@dataclass
class Data:
    source: str
    n: int
    G: int
    P_cmd: np.ndarray            # (n, G) bar
    P_in: np.ndarray             # (n, G) bar, what the model is given (measured if present)
    pressure_input: str          # "measured" | "commanded"
    pos: np.ndarray              # (n, 3) m, NaN where invalid
    valid: np.ndarray            # (n,) bool
    t: np.ndarray | None
    start: np.ndarray            # (n,) bool: first row of a run (time restarted)
    rest: np.ndarray             # (n,) bool: on start rows, the run began at rest at t = 0
    block: np.ndarray            # (n,) int: dwell (same command, same run and condition) or point
    unit: np.ndarray             # (n,) int: condition within a run (cross-validation unit), -1 none
    unit_names: list
    target: np.ndarray | None    # (n, G) bar: settled measured pressure of each row's dwell (lag filter)
    force: np.ndarray | None     # (n, 3) N known tip load
    quat: np.ndarray | None      # (n, 4) measured orientation
    dynamic_ok: bool             # time present and dwells with several samples
    notes: list = field(default_factory=list)


def _refuse_binary(path: Path) -> None:
    """A file with NUL bytes is binary, not a CSV: refused naming where, its bytes never echoed."""
    with path.open("rb") as f:
        offset = 0
        for block in iter(lambda: f.read(1 << 20), b""):
            i = block.find(b"\0")
            if i >= 0:
                raise InputError(f"{path}: binary data, not a CSV text file (a NUL byte at byte {offset + i}); "
                                 "give a CSV of softcli's columns (docs/interfaces.md)")
            offset += len(block)


def _read_table(data):
    import pandas as pd

    if isinstance(data, pd.DataFrame):
        return data.copy(), "data", lambda i: f"row {i}"
    path = Path(data)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a directory; give a CSV file (a run's log.csv or points.csv)")
    _refuse_binary(path)
    try:
        df = pd.read_csv(path, low_memory=False)
    except pd.errors.EmptyDataError:
        raise InputError(f"{path}: empty file (no header, no rows)") from None
    except (pd.errors.ParserError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not a readable CSV ({str(e).splitlines()[0]})") from None
    _warn_duplicate_columns(path)
    return df, str(path), lambda i: f"line {i + 2}"


def _warn(msg: str) -> None:
    """A warning about the data: stderr, so that stdout (and --json) stays the result alone."""
    import sys

    print(f"softcli: warning: {msg}", file=sys.stderr, flush=True)


def _warn_duplicate_columns(path: Path) -> None:
    """pandas renames a second `x` to `x.1` silently: say which name appears twice, and which is used."""
    import csv
    from collections import Counter

    with path.open(newline="", encoding="utf-8", errors="replace") as f:
        header = [c.strip() for c in next(csv.reader(f), [])]
    for name, count in Counter(header).items():
        if count > 1:
            where = [i + 1 for i, c in enumerate(header) if c == name]
            _warn(f"{path}: {count} columns named {name!r} (columns {', '.join(map(str, where))}): "
                  f"the first is used, the others are read as {name!r}.1, ... and ignored")


def _numeric(df, col, src, where, required=True):
    import pandas as pd

    s = df[col]
    v = pd.to_numeric(s, errors="coerce").to_numpy(dtype=float)
    txt = s.astype(str).str.strip()
    bad = np.isnan(v) & s.notna().to_numpy() & (txt != "").to_numpy() & (txt.str.lower() != "nan").to_numpy()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{src}: column {col!r}, {where(i)}: {s.iloc[i]!r} is not a number")
    if np.isinf(v).any():
        i = int(np.flatnonzero(np.isinf(v))[0])
        raise InputError(f"{src}: column {col!r}, {where(i)}: {s.iloc[i]!r} is not finite")
    if required and np.isnan(v).any():
        i = int(np.flatnonzero(np.isnan(v))[0])
        raise InputError(f"{src}: column {col!r}, {where(i)}: empty (every row needs it)")
    return v


POSITION_REACH = 2.0  # a tip farther from the base than this many robot lengths is in another unit


def _check_position_unit(pos, valid, length_m, src, where) -> None:
    """Positions are metres in the base frame: a tip farther from the base than POSITION_REACH times
    the robot's length cannot be one (data in mm, cm or 10x off), so the table is refused, naming
    the column and the value."""
    L = float(length_m) if length_m else 0.115
    dist = np.where(valid, np.sqrt(np.nansum(pos ** 2, axis=1)), 0.0)
    i = int(np.argmax(dist))
    if dist[i] <= POSITION_REACH * L:
        return
    k = int(np.nanargmax(np.abs(pos[i])))
    col, v = "xyz"[k], float(pos[i, k])
    raise InputError(f"{src}: column {col!r}, {where(i)}: {v:g} puts the tip {dist[i]:.3g} m from the base, "
                     f"{dist[i] / L:.1f} times the robot's length ({L:g} m): positions must be in metres in the "
                     f"base frame (is this column in mm or cm?); allowed up to {POSITION_REACH:g} x robot.length_m")


def load_measurements(data, n_groups: int, pressure_max_bar: float, length_m: float | None = None) -> Data:
    """Read and check a measurement table; raise InputError (one line) on anything unusable.
    length_m: the robot's length; positions farther than POSITION_REACH lengths from the base are refused.

    Long on purpose: it is one pass over the columns of docs/interfaces.md in their order (required
    pressures and positions, measured pressures, time, conditions, dwells, known loads, orientation),
    each a few lines that check and convert one group; split up, each piece would need most of the
    others' state.
    """
    # long: one column-by-column validation of a user's CSV, each check with its own message, in the
    # order a user reads them; split, the checks would pass the half-built table between functions
    df, src, where = _read_table(data)
    G = int(n_groups)
    req = [f"p{k + 1}_cmd" for k in range(G)] + ["x", "y", "z"]
    cols = [str(c).strip() for c in df.columns]
    df.columns = cols
    for c in req:
        if c not in cols:
            have = ", ".join(cols[:12]) + (", ..." if len(cols) > 12 else "")
            raise InputError(f"{src}: missing required column {c!r} (need {', '.join(req)}; have {have or 'none'})")
    if len(df) == 0:
        raise InputError(f"{src}: no data rows (only a header)")
    n = len(df)
    P_cmd = np.column_stack([_numeric(df, f"p{k + 1}_cmd", src, where) for k in range(G)])
    bad = (P_cmd < 0) | (P_cmd > pressure_max_bar + 1e-9)
    if bad.any():
        i, k = np.argwhere(bad)[0]
        raise InputError(f"{src}: column 'p{k + 1}_cmd', {where(int(i))}: {P_cmd[i, k]:g} bar is outside "
                         f"0..{pressure_max_bar:g} bar (robot.pressure_max_bar)")
    pos = np.column_stack([_numeric(df, c, src, where, required=False) for c in "xyz"])
    valid = np.all(np.isfinite(pos), axis=1)
    notes = []
    if "valid" in cols:
        vv = _numeric(df, "valid", src, where, required=False)
        valid &= ~(vv == 0)
    if valid.sum() < 10:
        raise InputError(f"{src}: only {int(valid.sum())} rows with a valid measured tip (x, y, z); "
                         "need at least 10 to diagnose")
    _check_position_unit(pos, valid, length_m, src, where)
    # measured pressures: the model's input when complete (they carry the regulator's own dynamics
    # and resolution); commanded otherwise
    meas_cols = [f"p{k + 1}" for k in range(G)]
    P_in, pin = P_cmd.copy(), "commanded"
    if all(c in cols for c in meas_cols):
        Pm = np.column_stack([_numeric(df, c, src, where, required=False) for c in meas_cols])
        over = np.nan_to_num(Pm, nan=0.0) > pressure_max_bar + 1e-9
        if over.any():
            i, k = np.argwhere(over)[0]
            _warn(f"{src}: measured pressure p{k + 1} reaches {np.nanmax(Pm[:, k]):g} bar ({int(over.sum())} value(s), "
                  f"first at {where(int(i))}), above the robot's pressure_max_bar = {pressure_max_bar:g} bar: "
                  f"taken as {pressure_max_bar:g} bar by the model")
        if np.all(np.isfinite(Pm)):
            P_in = np.clip(np.round(Pm / P_QUANTUM) * P_QUANTUM, 0.0, pressure_max_bar)
            pin = "measured"
        else:
            notes.append("measured pressures p1.. have gaps: the commanded pressures are used")
    # time
    t = None
    if "t" in cols:
        tt = _numeric(df, "t", src, where, required=False)
        if np.all(np.isfinite(tt)):
            t = tt
        else:
            notes.append("column t has gaps: time is not used")
    start = np.zeros(n, bool)
    start[0] = True
    if t is not None:
        start[1:] = np.diff(t) < -1e-12
    # condition within a run: the cross-validation unit
    seg = np.cumsum(start) - 1
    if "condition" in cols:
        c = df["condition"].astype(str).to_numpy()
        keys = [f"{s}:{x}" for s, x in zip(seg, c)]
        names = list(OrderedDict.fromkeys(keys))
        idx = {k: i for i, k in enumerate(names)}
        unit = np.array([idx[k] for k in keys])
        nseg = int(seg.max()) + 1
        unit_names = [k.split(":", 1)[1] + (f" (run {k.split(':', 1)[0]})" if nseg > 1 else "") for k in names]
    else:
        unit, unit_names = np.full(n, -1), []
    force = None
    if all(c in cols for c in ("fx", "fy", "fz")):
        F = np.column_stack([_numeric(df, c, src, where, required=False) for c in ("fx", "fy", "fz")])
        F = np.nan_to_num(F)
        if np.any(F != 0):
            force = F
    # blocks: a dwell (one command and one known load held in one run and condition), or a single point
    newb = np.zeros(n, bool)
    newb[0] = True
    newb[1:] = start[1:] | (unit[1:] != unit[:-1]) | np.any(np.abs(np.diff(P_cmd, axis=0)) > 1e-9, axis=1)
    if force is not None:
        newb[1:] |= np.any(np.abs(np.diff(force, axis=0)) > 1e-9, axis=1)
    block = np.cumsum(newb) - 1
    rest = np.zeros(n, bool)
    dynamic_ok = False
    if t is not None:
        ends = np.r_[np.flatnonzero(start)[1:], n]
        for s0, e in zip(np.flatnonzero(start), ends):
            dts = np.diff(t[s0:e])
            dt = float(np.median(dts)) if dts.size else 0.0
            rest[s0] = dt > 0 and t[s0] <= 1.5 * dt + 1e-9
        sizes = np.bincount(block)
        dynamic_ok = bool(valid.sum() >= 100 and np.median(sizes) >= 3 and np.all(np.diff(t)[~start[1:]] >= 0))
        if not dynamic_ok:
            notes.append("time is present but without dwells of several samples: lag and creep not tried")
    target = None
    if pin == "measured":
        # where the measured pressure of each row was heading: its dwell's last value when the dwell is
        # long enough to settle (this carries the regulator's resolution), else the command
        first = np.r_[0, np.flatnonzero(np.diff(block)) + 1]
        size = np.diff(np.r_[first, n])
        last = first + size - 1
        tb = np.where((size >= 4)[:, None], P_in[last], P_cmd[first])
        target = tb[block]
    quat = None
    if all(c in cols for c in ("qw", "qx", "qy", "qz")):
        q = np.column_stack([_numeric(df, c, src, where, required=False) for c in ("qw", "qx", "qy", "qz")])
        ok = np.all(np.isfinite(q), axis=1) & valid
        if ok.sum() >= 10:
            q[~ok] = np.nan
            quat = q
    return Data(source=src, n=n, G=G, P_cmd=P_cmd, P_in=P_in, pressure_input=pin, pos=pos, valid=valid, t=t,
                start=start, rest=rest, block=block, unit=unit, unit_names=unit_names, target=target, force=force, quat=quat,
                dynamic_ok=dynamic_ok, notes=notes)


# =============================================================================================
# the model with effects, evaluated at every row
# =============================================================================================
def _key(d: dict):
    return tuple(sorted((k, tuple(sorted((kk, tuple(vv) if isinstance(vv, list) else float(vv))
                                         for kk, vv in v.items()))) for k, v in d.items()))


class Evaluator:
    """Predicted measured tip (and orientation) of every row under a set of effects, with caches."""

    def __init__(self, data: Data, cfg_dict: dict):
        self.data = data
        self.cfg_dict = copy.deepcopy(cfg_dict)
        self.cfg_dict["effects"] = {}
        self._models: dict = {}
        self._solves: OrderedDict = OrderedDict()
        self._max_cached = int(min(48, max(4, 4e8 // (96 * max(data.n, 1)))))  # <= ~400 MB of solves
        self.solves = 0
        self.unconverged = 0
        self._weight_rows = None

    def model(self, static: dict):
        from ..config import robot_config_from_dict
        from ..model import RobotModel

        k = _key(static)
        m = self._models.get(k)
        if m is None:
            d = copy.deepcopy(self.cfg_dict)
            d["effects"] = copy.deepcopy(static)
            m = RobotModel(robot_config_from_dict(d, "diagnose candidate"))
            if len(self._models) > 256:
                self._models.clear()
            self._models[k] = m
        return m

    def _solve(self, model, P, rows, force):
        """Rod ends and rotations at the rows `rows` (indices) for pressures P (n, G) and known tip
        loads `force` (n, 3) in the base frame, or None."""
        D = self.data
        tips = np.full((D.n, 3), np.nan)
        rots = np.full((D.n, 3, 3), np.nan)
        if rows.size == 0:
            return tips, rots
        if force is None:
            groups = [(None, rows)]
        else:
            Fr = force[rows]
            uf, inv = np.unique(Fr, axis=0, return_inverse=True)
            groups = [(uf[j], rows[inv.ravel() == j]) for j in range(len(uf))]
        for F, rr in groups:
            u, inv = np.unique(P[rr], axis=0, return_inverse=True)
            res = model.forward_batch(u, tip_force=F, tracked=False)
            self.solves += len(u)
            self.unconverged += int((~res.converged).sum())
            inv = inv.ravel()
            tips[rr] = res.tips[inv]
            rots[rr] = res.rotations[inv]
        return tips, rots

    def predict(self, effects: dict, rows: np.ndarray | None = None):
        """(positions (n, 3) m, rotations (n, 3, 3)) as measured, NaN outside `rows` (bool mask).

        Each effect acts where its registry entry says: pressure filters on the input pressures,
        static effects in the model, deflection filters on the solved tips, then the sensor.
        """
        D = self.data
        fxp = fx.Pipeline(effects)  # the one order: pressure -> static -> deflection -> sensor
        dyn = D.t is not None
        timing = fx.RowTiming(D.t, D.start, D.rest, D.target) if dyn else None
        mask = D.valid if rows is None else rows
        need = np.flatnonzero(np.ones(D.n, bool) if (fxp.deflection and dyn) else mask)
        model = self.model(fxp.static)
        tips, rots = self._tips(model, fxp if dyn else None, timing, need, self._loads_in_base(effects, model))
        tips = model.tracked_point(tips, rots)
        if fxp.deflection:
            rest = self._rest_tip(model, fxp.static)
            tips = rest + fxp.deflections(tips - rest, timing)
        return fxp.measured(tips, rots)

    def _loads_in_base(self, effects: dict, model=None):
        """(key, loads): the known tip loads in the base frame, and what they depend on. A load along
        the configured gravity is a hung weight: it hangs along the candidate model's gravity (which
        mount_tilt turns), as the rig hangs it, and no sensor effect turns it; every other load is
        turned from the measurement frame into the base frame by the sensor effects that turn vectors
        (frame_rotation)."""
        if self.data.force is None:
            return (), None
        fxp = fx.Pipeline(effects)
        turning = fxp.turning
        F = fxp.load_to_base(self.data.force)
        weight = self._weights()
        key = tuple(_key({e.name: p}) for e, p in turning)
        if weight.any():
            g_nom = self._gravity_configured()
            g = g_nom if model is None else np.asarray(model.gravity_m_s2, float)
            F = np.where(weight[:, None], np.linalg.norm(self.data.force, axis=1)[:, None] / np.linalg.norm(g_nom)
                         * g[None, :], F)
            key += (("gravity", tuple(np.round(g, 15))),)
        return key, F

    def _gravity_configured(self) -> np.ndarray:
        from ..units import gravity_vector

        return gravity_vector((self.cfg_dict.get("robot") or {}).get("gravity_m_s2", gravity_vector()))

    def _weights(self) -> np.ndarray:
        """(n,) bool: rows whose known load points along the configured gravity (a hung weight)."""
        if self._weight_rows is None:
            F = self.data.force
            g = self._gravity_configured()
            nF, ng = np.linalg.norm(F, axis=1), float(np.linalg.norm(g))
            self._weight_rows = (nF > 0) & (ng > 0) & (F @ g >= (1 - 1e-6) * nF * max(ng, 1e-300))
        return self._weight_rows

    def _tips(self, model, fxp, timing, need, loads):
        """The model's rod ends and rotations at the rows `need` (cached by what the statics depend
        on), after the pipeline's pressure filters (fxp None: a table without time, no filters),
        under the known loads."""
        D = self.data
        load_key, force = loads
        pressure_filters = fxp.pressure if fxp is not None else []
        k = (model.solve_key(), tuple(_key({e.name: p}) for e, p in pressure_filters), load_key,
             hashlib.blake2b(need.tobytes(), digest_size=12).digest())
        hit = self._solves.get(k)
        if hit is None:
            P = D.P_in if fxp is None else fxp.pressures(D.P_in, timing, model.pressure_max_bar)
            hit = self._solve(model, P, need, force)
            self._solves[k] = hit
            while len(self._solves) > self._max_cached:
                self._solves.popitem(last=False)
        else:
            self._solves.move_to_end(k)
        return hit

    def _rest_tip(self, model, static):
        """The unloaded, unpressurised tip of the model (where deflections are measured from)."""
        rk = ("rest", _key(static))
        rest = self._solves.get(rk)
        if rest is None:
            rest = model.forward_batch(np.zeros((1, self.data.G))).tips[0]
            self._solves[rk] = rest
        return rest


# =============================================================================================
# fits
# =============================================================================================
@dataclass
class Fit:
    names: tuple
    x: np.ndarray
    effects: dict                 # the effective effects (base config's and fitted, exact values)
    pred: np.ndarray              # (n, 3) m at the fit rows
    rmse_mm: float
    rss: float
    nres: int
    J: np.ndarray | None = None   # (m, p) Jacobian of the residuals [mm] at x
    r: np.ndarray | None = None   # residuals [mm] at x
    heldout: np.ndarray | None = None  # (n, 3) held-out predictions
    heldout_rmse_mm: float = float("nan")
    evaluations: int = 0


class Fitter:
    def __init__(self, ev: Evaluator, base_effects: dict, fit_rows: np.ndarray, folds: np.ndarray):
        self.ev = ev
        self.base = copy.deepcopy(base_effects)
        self.rows = fit_rows
        self.idx = np.flatnonzero(fit_rows)
        self.folds = folds
        self.meas = ev.data.pos
        self._bounds: dict = {}  # effect -> its (lower, upper) for this robot (EffectSpec.bounds_for)

    # ---- parameter vectors -------------------------------------------------------------------
    def layout(self, names):
        sl, i = {}, 0
        for n in names:
            s = fx.EFFECTS[n]
            sl[n] = slice(i, i + s.size)
            i += s.size
        return sl, i

    def bounds(self, names):
        lo, hi = [], []
        for n in names:
            if n not in self._bounds:
                from ..config import robot_config_from_dict

                self._bounds[n] = fx.EFFECTS[n].bounds_for(robot_config_from_dict(self.ev.cfg_dict))
            lo += list(self._bounds[n][0])
            hi += list(self._bounds[n][1])
        return np.array(lo), np.array(hi)

    def effects_of(self, names, x, exact=True):
        sl, _ = self.layout(names)
        eff = copy.deepcopy(self.base)
        for n in names:
            eff[n] = fx.EFFECTS[n].parameters_of(x[sl[n]], exact=exact)
        return eff

    def residual(self, names, x, rows=None):
        rows = self.rows if rows is None else rows
        try:
            pred, _ = self.ev.predict(self.effects_of(names, x), rows)
        except InputError:  # parameters the model refuses (E(p) <= 0 somewhere): as far off as can be
            pred = np.full((self.ev.data.n, 3), np.nan)
        r = ((pred[rows] - self.meas[rows]) * 1e3).ravel()
        return np.nan_to_num(r, nan=1e3, posinf=1e3, neginf=-1e3), pred

    def jacobian(self, names, x, r0, rows=None, cols=None):
        lo, hi = self.bounds(names)
        steps = np.concatenate([fx.EFFECTS[n].step for n in names])
        cols = np.arange(x.size) if cols is None else cols
        J = np.empty((r0.size, len(cols)))
        for c, j in enumerate(cols):
            h = steps[j] if x[j] + steps[j] <= hi[j] else -steps[j]
            xj = x.copy()
            xj[j] += h
            J[:, c] = (self.residual(names, xj, rows)[0] - r0) / h
        return J

    def nominal(self) -> Fit:
        r, pred = self.residual((), np.zeros(0))
        f = Fit((), np.zeros(0), copy.deepcopy(self.base), pred, float(np.sqrt(np.mean(r.reshape(-1, 3) ** 2) * 3)),
                float(r @ r), r.size, r=r)
        f.heldout = pred
        f.heldout_rmse_mm = f.rmse_mm
        return f

    def fit(self, names, x0: np.ndarray, new: str | None = None, only_new: bool = False) -> Fit:
        """least_squares over the parameters of `names` from x0 (the new effect's starts are tried).

        only_new: the other effects' parameters stay at x0 (a cheap screening fit, no Jacobian kept).
        """
        from scipy.optimize import least_squares

        names = tuple(names)
        lo, hi = self.bounds(names)
        sl, p = self.layout(names)
        x0 = np.clip(np.asarray(x0, float), lo, hi)
        count = [0]
        if new is not None:
            best = None
            for s in fx.EFFECTS[new].starts:
                x = x0.copy()
                x[sl[new]] = s
                x = np.clip(x, lo, hi)
                r, _ = self.residual(names, x)
                count[0] += 1
                c = float(r @ r)
                if best is None or c < best[0]:
                    best = (c, x)
            x0 = best[1]
        free = np.arange(p)[sl[new]] if (only_new and new is not None) else np.arange(p)
        scale = np.concatenate([fx.EFFECTS[n].scale for n in names])
        # trf takes only tiny steps from a point on a bound (tip_mass = 0 g): start just inside
        x0 = x0.copy()
        x0[free] = np.clip(x0[free], (lo + 0.01 * scale)[free], (hi - 0.01 * scale)[free])
        cache = {}

        def full(xf):
            x = x0.copy()
            x[free] = xf
            return x

        def fun(xf):
            count[0] += 1
            r, _ = self.residual(names, full(xf))
            cache["x"], cache["r"] = xf.copy(), r
            return r

        def jac(xf):
            x = full(xf)
            r0 = cache["r"] if "x" in cache and np.array_equal(cache["x"], xf) else self.residual(names, x)[0]
            count[0] += xf.size
            return self.jacobian(names, x, r0, cols=free)

        sol = least_squares(fun, x0[free], jac=jac, bounds=(lo[free], hi[free]), x_scale=scale[free], method="trf",
                            ftol=1e-9, xtol=1e-9, gtol=1e-10, max_nfev=40)
        x = full(sol.x)
        r, pred = self.residual(names, x)
        J = None
        if not only_new:
            J = self.jacobian(names, x, r)
            count[0] += 1 + x.size
        rss = float(r @ r)
        return Fit(names, x, self.effects_of(names, x), pred, float(np.sqrt(rss / (r.size / 3))), rss, r.size,
                   J=J, r=r, evaluations=count[0])

    def crossval(self, f: Fit) -> Fit:
        """Held-out predictions: each fold refitted without its rows (two Gauss-Newton steps from the
        full fit with its Jacobian; exact for the sensor effects), then predicting them."""
        if not f.names:
            f.heldout = f.pred
            f.heldout_rmse_mm = f.rmse_mm
            return f
        lo, hi = self.bounds(f.names)
        H = np.full((self.ev.data.n, 3), np.nan)
        fold_of_res = np.repeat(self.folds[self.idx], 3)
        for k in np.unique(self.folds[self.idx]):
            tr = fold_of_res != k
            Jt = f.J[tr]
            x = f.x.copy()
            r_tr = f.r[tr]
            train_rows = self.rows & (self.folds != k)
            for it in range(2):
                dx = np.linalg.lstsq(Jt, -r_tr, rcond=1e-10)[0]
                x = np.clip(x + dx, lo, hi)
                if it == 0:
                    r_tr = self.residual(f.names, x, train_rows)[0]
            rows_k = self.rows & (self.folds == k)
            pred, _ = self.ev.predict(self.effects_of(f.names, x), rows_k)
            H[rows_k] = pred[rows_k]
        f.heldout = H
        e = ((H - self.meas)[self.rows] * 1e3)
        f.heldout_rmse_mm = float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
        return f

    def start_vector(self, names, prev: Fit):
        """Parameters of `names`: the previous fit's where it has them, else the base config's, else neutral."""
        sl, p = self.layout(names)
        psl, _ = self.layout(prev.names)
        x = np.zeros(p)
        for n in names:
            if n in prev.names:
                x[sl[n]] = prev.x[psl[n]]
            elif n in self.base:
                x[sl[n]] = fx.EFFECTS[n].vector(self.base[n])
            else:
                x[sl[n]] = fx.EFFECTS[n].neutral()
        return x


# =============================================================================================
# statistics
# =============================================================================================
def _sq_err_mm2(pred, meas, rows):
    return np.sum(((pred - meas)[rows] * 1e3) ** 2, axis=1)


def compare(before: np.ndarray, after: np.ndarray, meas, rows, block, sigma_axis: np.ndarray, k_added: int,
            rss_before: float, rss_after: float, nres: int) -> dict:
    """How much `after` improves on `before` on held-out data.

    score: the drop of the mean square error in noise variances; explained: the fraction of the
    excess over the noise that it removes; z: the improvement over what noise alone could give
    (if `before` were right, sum(e_b^2 - e_a^2) = sum(2 r d - d^2) with r noise, d the change of
    prediction: its spread is 2 sqrt(sum sigma^2 d^2)); z_blocks: a paired test over dwells/points
    (reported); delta_bic: the in-sample BIC change.
    """
    sigma2 = float(np.sum(sigma_axis**2))
    eb = _sq_err_mm2(before, meas, rows)
    ea = _sq_err_mm2(after, meas, rows)
    dlt = (after - before)[rows] * 1e3
    spread = 2.0 * math.sqrt(float(np.sum(dlt**2 * sigma_axis**2)))
    z = float(np.sum(eb - ea) / spread) if spread > 0 else 0.0
    zb = paired_z(eb - ea, block[rows])
    score = float((eb.mean() - ea.mean()) / sigma2)
    explained = float((eb.mean() - ea.mean()) / max(eb.mean() - sigma2, S_MIN * sigma2))
    dbic = float(nres * math.log(max(rss_after, 1e-300) / max(rss_before, 1e-300)) + k_added * math.log(nres))
    return {"score": score, "z": z, "z_blocks": zb, "delta_bic": dbic, "explained": explained,
            "mse_before": float(eb.mean()), "mse_after": float(ea.mean())}


def paired_z(d: np.ndarray, block: np.ndarray) -> float:
    """Evidence that the per-row differences d are positive, pairing rows by block (dwell or point):
    the larger of a t statistic of the block means and a Wilcoxon signed-rank z (robust to skew)."""
    from scipy.stats import rankdata

    ub, inv = np.unique(block, return_inverse=True)
    db = np.bincount(inv, weights=d) / np.bincount(inv)
    nb = db.size
    if nb < 3:
        return 0.0
    sd = float(np.std(db, ddof=1))
    zt = float(np.mean(db) / (sd / math.sqrt(nb))) if sd > 0 else 0.0
    nz = db[db != 0]
    m = nz.size
    zw = 0.0
    if m >= 3:
        r = rankdata(np.abs(nz))
        wp = float(r[nz > 0].sum())
        zw = (wp - m * (m + 1) / 4) / math.sqrt(m * (m + 1) * (2 * m + 1) / 24)
    return max(zt, zw)


def significant(m: dict) -> bool:
    if m.get("screened"):
        return False
    return (m["score"] >= S_MIN and m["z"] >= Z_MIN and m["delta_bic"] < 0
            and m.get("explained", 1.0) >= EXPLAIN_MIN)


def _mad_sigma(v):
    med = np.median(v, axis=0)
    return 1.4826 * np.median(np.abs(v - med), axis=0)


def _trimmed_sigma(v, k: float = 3.5):
    """Per-column RMS about the median of the values within k robust sigmas of it: nearly the
    efficiency of the standard deviation on Gaussian noise (a MAD needs 2.7 times the samples for the
    same precision), still deaf to a few outliers."""
    med = np.median(v, axis=0)
    mad = np.maximum(_mad_sigma(v), 1e-12)
    out = np.empty(v.shape[1])
    for j in range(v.shape[1]):
        x = v[:, j] - med[j]
        x = x[np.abs(x) <= k * mad[j]]
        out[j] = math.sqrt(float(np.mean(x**2))) if x.size else mad[j]
    return out


# relative standard error of a noise variance (summed over 3 axes) from N overlapping second
# differences (neighbours correlate -2/3 and 1/6: about N/1.94 independent ones): MAD-based
# 2 sqrt(1.36 x 1.94 / (3 N)), trimmed-RMS-based sqrt(2 x 1.94 / (3 N))
def noise_rel_se(n: int, robust: str) -> float:
    n = max(int(n), 1)
    return (2 * math.sqrt(1.36 * 1.94 / (3 * n))) if robust == "mad" else math.sqrt(2 * 1.94 / (3 * n))


def noise_floor(data: Data, resid_mm: np.ndarray) -> tuple[np.ndarray, str, int]:
    # resid_mm: (n, 3) measured - model [mm] of the nominal model, NaN at the rows not fitted
    """Per-axis noise RMS [mm] of one row: second differences (robust) of repeated samples in the
    settled part of each dwell (its second half; all but the first sample of a dwell shorter than 6);
    without repeats, of the residual along neighbouring points (an upper bound where the model's
    error changes from point to point: `Diagnosis.check_noise_floor` caps it by a clean fit)."""
    D = data
    n = D.n
    b = D.block
    first = np.r_[0, np.flatnonzero(np.diff(b)) + 1]
    size = np.diff(np.r_[first, n])
    pos_in = np.arange(n) - np.repeat(first, size)
    length = np.repeat(size, size)
    i = np.arange(1, n - 1)
    # the settled half of a long dwell; of a short one (< 6 samples) all but its first sample
    settled = np.where(length >= 6, (length - 1) / 2.0, 1.0)
    ok = ((b[i - 1] == b[i]) & (b[i + 1] == b[i]) & D.valid[i - 1] & D.valid[i] & D.valid[i + 1]
          & (pos_in[i - 1] >= settled[i]))
    if ok.sum() >= 30:
        j = i[ok]
        d2 = (D.pos[j + 1] - 2 * D.pos[j] + D.pos[j - 1]) * 1e3
        return _mad_sigma(d2) / math.sqrt(6.0), "repeated samples within each dwell (second differences)", int(ok.sum())
    # neighbouring fitted rows of the same condition: second differences of the nominal residual,
    # over triplets of points equally spaced on a line in pressure space under the same known load.
    # There a model error that is smooth in the pressures enters only at second order (its
    # curvature times the step squared); a triplet that jumps (random rows, a load hung between
    # rows, the turn of a path) would let the model error itself in, and is left out.
    R = np.asarray(resid_mm, float)
    vi = np.flatnonzero(np.all(np.isfinite(R), axis=1))
    u = D.unit[vi]
    seg = np.cumsum(D.start)[vi]
    same = (u[2:] == u[1:-1]) & (u[1:-1] == u[:-2]) & (seg[2:] == seg[:-2])
    a_, m0, c_ = vi[:-2], vi[1:-1], vi[2:]
    P = D.P_cmd
    step = np.maximum(np.linalg.norm(P[m0] - P[a_], axis=1), np.linalg.norm(P[c_] - P[m0], axis=1))
    bend = np.linalg.norm(P[c_] - 2 * P[m0] + P[a_], axis=1)
    smooth = same & (bend <= TRIPLET_BEND * step + 1e-9)
    if D.force is not None:
        F = D.force
        smooth &= np.all(np.abs(F[c_] - F[m0]) < 1e-9, axis=1) & np.all(np.abs(F[m0] - F[a_]) < 1e-9, axis=1)
    if smooth.sum() >= 10:
        a, m_, c = a_[smooth], m0[smooth], c_[smooth]
        d2 = R[c] - 2 * R[m_] + R[a]
        return (_trimmed_sigma(d2) / math.sqrt(6.0),
                f"neighbouring points (second differences of the residual over {int(smooth.sum())} triplets equally "
                "spaced in pressure under one load, where a smooth model error enters only at second order)",
                int(smooth.sum()))
    if same.sum() >= 10:
        a, m_, c = vi[:-2][same], vi[1:-1][same], vi[2:][same]
        d2 = R[c] - 2 * R[m_] + R[a]
        return (_mad_sigma(d2) / math.sqrt(6.0), "neighbouring points (second differences of the residual; "
                "too few equally spaced triplets, so an upper bound where the model error changes from point to point)",
                int(same.sum()))
    return _mad_sigma(R[vi]), "spread of the residual itself (an upper bound: no repeats in the data)", int(vi.size)


def make_folds(data: Data, rows: np.ndarray, heldout: str) -> tuple[np.ndarray, dict]:
    """Fold of every row: whole conditions (trajectories, sweeps) or contiguous blocks of dwells."""
    D = data
    folds = np.full(D.n, -1)
    units = np.unique(D.unit[rows]) if heldout == "condition" else np.array([])
    units = units[units >= 0]
    if heldout == "condition" and units.size >= 2:
        K = min(MAX_FOLDS, units.size)
        sizes = {u: int(np.sum(rows & (D.unit == u))) for u in units}
        load = np.zeros(K)
        assign = {}
        for u in sorted(units, key=lambda u: -sizes[u]):
            k = int(np.argmin(load))
            assign[u] = k
            load[k] += sizes[u]
        for u, k in assign.items():
            folds[D.unit == u] = k
        info = {"by": "condition", "folds": K,
                "units": [[D.unit_names[u] for u in units if assign[u] == k] for k in range(K)]}
        return folds, info
    K = 5
    blocks = np.unique(D.block[rows])
    edges = np.linspace(0, blocks.size, K + 1).round().astype(int)
    for k in range(K):
        sel = np.isin(D.block, blocks[edges[k]:edges[k + 1]])
        folds[sel] = k
    why = "" if heldout == "contiguous" else " (fewer than 2 conditions in the data)"
    return folds, {"by": "contiguous blocks of dwells/points" + why, "folds": K}


# =============================================================================================
# localisation of the disagreement
# =============================================================================================
def localise(D: Data, pred: np.ndarray, sigma_axis: np.ndarray, rows: np.ndarray) -> dict:
    R = (D.pos - pred) * 1e3                  # measured - model [mm]
    Rv = R[rows]
    s2 = float(np.sum(sigma_axis**2))
    out = {}
    ax = {}
    for k, a in enumerate("xyz"):
        rms = float(np.sqrt(np.mean(Rv[:, k] ** 2)))
        ax[a] = {"rms_mm": rms, "mean_mm": float(np.mean(Rv[:, k])), "noise_mm": float(sigma_axis[k]),
                 "excess_mm": float(math.sqrt(max(rms**2 - sigma_axis[k] ** 2, 0.0)))}
    out["axis"] = ax
    pm = D.P_cmd.max(axis=1)
    edges = [0.0, 0.5, 1.0, 1.5, np.inf]
    reg = []
    for lo_, hi_ in zip(edges[:-1], edges[1:]):
        sel = rows & (pm >= lo_) & (pm < hi_)
        if sel.sum() >= 3:
            e2 = np.sum(R[sel] ** 2, axis=1).mean()
            reg.append({"max_pressure_bar": [lo_, None if not np.isfinite(hi_) else hi_], "rows": int(sel.sum()),
                        "rms_mm": float(math.sqrt(e2)), "excess_mm": float(math.sqrt(max(e2 - s2, 0.0)))})
    out["pressure"] = reg
    grp = []
    dom = np.argmax(D.P_cmd, axis=1)
    for g in range(D.G):
        sel = rows & (dom == g) & (pm > 0.05)
        if sel.sum() >= 3:
            e2 = np.sum(R[sel] ** 2, axis=1).mean()
            grp.append({"group": g + 1, "rows": int(sel.sum()), "rms_mm": float(math.sqrt(e2))})
    out["dominant_group"] = grp
    # first / middle / last third of the rows (in their order): a drift, or a change during the session
    idx = np.flatnonzero(rows)
    thirds = []
    if idx.size >= 9:
        for part in np.array_split(idx, 3):
            e2 = float(np.sum(R[part] ** 2, axis=1).mean())
            thirds.append({"rows": int(part.size), "from_row": int(part[0]), "to_row": int(part[-1]),
                           "rms_mm": math.sqrt(e2), "excess_mm": math.sqrt(max(e2 - s2, 0.0))})
    out["order"] = thirds
    out["load"] = _by_load(D, R, rows, s2)
    out["load_direction"] = _by_load_direction(D, R, rows, s2)
    # early / late in each dwell, and along / against the motion from the previous dwell
    b = D.block
    first = np.r_[0, np.flatnonzero(np.diff(b)) + 1]
    size = np.diff(np.r_[first, D.n])
    pos_in = np.arange(D.n) - np.repeat(first, size)
    length = np.repeat(size, size)
    if np.median(size) >= 3:
        early = rows & (pos_in < length / 3.0)
        late = rows & (pos_in >= 2 * length / 3.0)
        if early.sum() >= 3 and late.sum() >= 3:
            re_ = float(np.sqrt(np.sum(R[early] ** 2, axis=1).mean()))
            rl_ = float(np.sqrt(np.sum(R[late] ** 2, axis=1).mean()))
            out["dwell"] = {"early_rms_mm": re_, "late_rms_mm": rl_, "early_over_late": re_ / max(rl_, 1e-9)}
    # motion: from the model's steady tip of the previous dwell to this one's. A lag leaves the
    # measurement behind early in the dwell (early - late residual against the motion); creep keeps
    # it moving on late (the same sign, spread over the dwell); a static effect shows neither.
    last = np.r_[first[1:] - 1, D.n - 1]
    ok = np.all(np.isfinite(pred[last]), axis=1)
    lagv = []
    run = np.cumsum(D.start)
    for j in range(1, len(first)):
        i0, i1 = first[j], last[j]
        if run[i0] != run[first[j - 1]] or not (ok[j] and ok[j - 1]):
            continue
        sel = np.arange(i0, i1 + 1)
        sel = sel[rows[sel]]
        if sel.size == 0:
            continue
        v = (pred[i1] - pred[last[j - 1]]) * 1e3
        nv = float(np.linalg.norm(v))
        if nv > 1.0 and sel.size >= 4:
            h = sel.size // 2
            lagv.append(float((R[sel[:h]].mean(axis=0) - R[sel[h:]].mean(axis=0)) @ (v / nv)))
    if len(lagv) >= 5:
        a = np.array(lagv)
        sd = a.std(ddof=1)
        out["motion"] = {"early_minus_late_along_motion_mm": float(a.mean()),
                         "z": float(a.mean() / (sd / math.sqrt(a.size))) if sd > 0 else 0.0, "moves": int(a.size)}
    out["summary"] = _localisation_text(out, s2)
    return out


def _by_load(D: Data, R: np.ndarray, rows: np.ndarray, s2: float) -> list:
    """The residual without known load and under the lighter and heavier half of the loads."""
    if D.force is None:
        return []
    mag = np.linalg.norm(D.force, axis=1)
    loaded = rows & (mag > 1e-6)
    bins = [rows & (mag <= 1e-6)]
    if loaded.sum() >= 6:
        mid = float(np.median(mag[loaded]))
        bins += [loaded & (mag <= mid), loaded & (mag > mid)]
    else:
        bins.append(loaded)
    out = []
    for sel in bins:
        if sel.sum() >= 3:
            e2 = float(np.sum(R[sel] ** 2, axis=1).mean())
            out.append({"load_n": [float(mag[sel].min()), float(mag[sel].max())], "rows": int(sel.sum()),
                        "rms_mm": math.sqrt(e2), "excess_mm": math.sqrt(max(e2 - s2, 0.0))})
    return out


def _by_load_direction(D: Data, R: np.ndarray, rows: np.ndarray, s2: float) -> list:
    """The residual under the known loads by the load's main direction (+x, -x, ... in the measurement frame)."""
    if D.force is None:
        return []
    mag = np.linalg.norm(D.force, axis=1)
    loaded = rows & (mag > 1e-6)
    if loaded.sum() < 6:
        return []
    k = np.argmax(np.abs(D.force), axis=1)
    sign = np.sign(D.force[np.arange(D.n), k])
    out = []
    for ax in range(3):
        for sg in (1.0, -1.0):
            sel = loaded & (k == ax) & (sign == sg)
            if sel.sum() >= 3:
                e2 = float(np.sum(R[sel] ** 2, axis=1).mean())
                out.append({"direction": ("+" if sg > 0 else "-") + "xyz"[ax], "rows": int(sel.sum()),
                            "rms_mm": math.sqrt(e2), "excess_mm": math.sqrt(max(e2 - s2, 0.0))})
    return out


def _load_direction_text(dirs: list, s2: float) -> str | None:
    if len(dirs) < 2:
        return None
    w = max(dirs, key=lambda d: d["excess_mm"])
    rest = [d["excess_mm"] for d in dirs if d is not w]
    if w["excess_mm"] > 2 * max(rest) + 0.1 and w["excess_mm"] ** 2 > s2:
        return (f"largest under loads along {w['direction']} ({w['rms_mm']:.2f} mm RMS against "
                + ", ".join(f"{d['rms_mm']:.2f} mm along {d['direction']}" for d in dirs if d is not w) + ")")
    return None


def _load_text(bins: list) -> str | None:
    if len(bins) < 2:
        return None
    first, last = bins[0], bins[-1]
    span = f"{last['rms_mm']:.2f} mm RMS under {last['load_n'][0]:.3g}-{last['load_n'][1]:.3g} N, {first['rms_mm']:.2f} mm " + (
        "without load" if first["load_n"][1] <= 1e-6 else f"under {first['load_n'][0]:.3g}-{first['load_n'][1]:.3g} N")
    if last["excess_mm"] > 1.5 * first["excess_mm"] + 0.1:
        return "grows with the known load: " + span
    return "does not grow with the known load (" + span + ")"


def _localisation_text(loc: dict, s2: float) -> str:
    ax = loc["axis"]
    exc = {a: v["excess_mm"] for a, v in ax.items()}
    tot = math.sqrt(sum(e**2 for e in exc.values()))
    if tot < 0.3 * math.sqrt(s2):
        return "the residual is at the noise floor on every axis"
    big = [a for a in "xyz" if exc[a] >= 0.5 * max(exc.values())]
    parts = [f"mostly in {'/'.join(big)} (excess over noise " + ", ".join(f"{a} {exc[a]:.2f}" for a in "xyz") + " mm)"]
    means = [a for a in "xyz"
             if abs(ax[a]["mean_mm"]) > 0.5 * max(ax[a]["rms_mm"], 1e-9) and abs(ax[a]["mean_mm"]) > 0.5 * ax[a]["noise_mm"]]
    if means:
        parts.append("a constant bias in " + ", ".join(f"{a} ({ax[a]['mean_mm']:+.2f} mm)" for a in means))
    reg = loc.get("pressure") or []
    if len(reg) >= 2:
        w = max(reg, key=lambda r: r["excess_mm"])
        lo_ = min(reg, key=lambda r: r["excess_mm"])
        if w["excess_mm"] > 2 * lo_["excess_mm"] + 0.1:
            def span(r):
                a, b = r["max_pressure_bar"]
                return f"{a:g} bar and above" if b is None else f"{a:g}-{b:g} bar"

            parts.append(f"grows with pressure: largest at max pressure {span(w)} ({w['rms_mm']:.2f} mm RMS), "
                         f"smallest at {span(lo_)} ({lo_['rms_mm']:.2f} mm)" if reg.index(w) > reg.index(lo_) else
                         f"largest at max pressure {span(w)} ({w['rms_mm']:.2f} mm RMS), smallest at {span(lo_)} "
                         f"({lo_['rms_mm']:.2f} mm)")
    grp = loc.get("dominant_group") or []
    if len(grp) >= 2:
        w = max(grp, key=lambda g: g["rms_mm"])
        others = sorted(g["rms_mm"] for g in grp if g is not w)
        ref = others[len(others) // 2]
        if w["rms_mm"] > 1.5 * ref and w["rms_mm"] ** 2 - s2 > 0.25 * s2:
            span = f"{others[0]:.2f}" if len(others) == 1 else f"{others[0]:.2f}-{others[-1]:.2f}"
            parts.append(f"largest where group {w['group']} dominates ({w['rms_mm']:.2f} mm RMS against {span} mm "
                         "where the others do)")
    thirds = loc.get("order") or []
    if len(thirds) == 3:
        lo3, hi3 = min(t["excess_mm"] for t in thirds), max(t["excess_mm"] for t in thirds)
        if hi3 > 2 * lo3 + 0.1 and hi3 ** 2 > s2:
            w = max(thirds, key=lambda t: t["excess_mm"])
            name = ["first", "middle", "last"][thirds.index(w)]
            parts.append(f"changes along the data: largest in its {name} third ({w['rms_mm']:.2f} mm RMS, rows "
                         f"{w['from_row']}-{w['to_row']})")
    by_load = _load_text(loc.get("load") or [])
    if by_load:
        parts.append(by_load)
    by_dir = _load_direction_text(loc.get("load_direction") or [], s2)
    if by_dir:
        parts.append(by_dir)
    dw = loc.get("dwell")
    if dw and dw["early_over_late"] > 1.3:
        parts.append(f"larger early in each dwell ({dw['early_rms_mm']:.2f} vs {dw['late_rms_mm']:.2f} mm late): "
                     "time-dependent")
    mo = loc.get("motion")
    if mo and abs(mo["z"]) > 4 and abs(mo["early_minus_late_along_motion_mm"]) > 0.2:
        parts.append("depends on the direction of motion: early in a dwell the tip is "
                     + ("behind" if mo["early_minus_late_along_motion_mm"] < 0 else "ahead of")
                     + f" where it settles, by {abs(mo['early_minus_late_along_motion_mm']):.2f} mm along the move")
    return "; ".join(parts)


# =============================================================================================
# figures
# =============================================================================================
def _figures(D: Data, before, after, rows, names, cands, sigma_axis, out_dir) -> list[str]:
    """residuals.png and (with candidates) candidates.png in out_dir, in the house style
    (softcli.report.style: journal width, 8-9 pt, Okabe-Ito colours, 300 dpi)."""
    from ..report.style import save

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    p1 = out / "residuals.png"
    save(residual_figure(D, before, after, rows, names, sigma_axis), p1)
    paths = [str(p1)]
    if cands:
        p2 = out / "candidates.png"
        save(candidates_figure(cands, sigma_axis), p2)
        paths.append(str(p2))
    return paths


def _styled(build):
    """`build` under the house style, matplotlib imported only when drawn (softcli.figstyle.styled)."""
    from ..figstyle import styled

    return styled(build)


@_styled
def residual_figure(D: Data, before, after, rows, names, sigma_axis):
    """The tip position residual per axis [mm] before and after, against the largest commanded pressure
    and (when the data has times) against time: a Figure two columns wide."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from ..report.style import (DOUBLE, MEASURED, OKABE_ITO, figure_legend, fit_text, new_figure, panel_width,
                                set_title, suptitle)

    Rb = (D.pos - before)[rows] * 1e3
    Ra = (D.pos - after)[rows] * 1e3
    pm = D.P_cmd.max(axis=1)[rows]
    label_after = "after: " + (" + ".join(names) if names else "nominal (nothing added)")
    has_t = D.t is not None
    if has_t:
        # one time axis across runs: each run continues where the previous ended
        run = np.cumsum(D.start) - 1
        tt = np.empty_like(D.t)
        offs = 0.0
        for r in range(run.max() + 1):
            sel = run == r
            tt[sel] = D.t[sel] + offs
            offs = tt[sel].max() + 1.0
        tt = tt[rows]
    panels = [("pressure", "before"), ("pressure", "after")] + ([("time", "before"), ("time", "after")] if has_t else [])
    fig = new_figure(DOUBLE, 6.2)
    gs = fig.add_gridspec(3, len(panels))
    styles = {"before": dict(color="0.45", marker="o", ms=1.8, alpha=0.6, ls="none"),
              "after": dict(color=MEASURED["color"], marker="s", ms=1.6, alpha=0.6, ls="none")}
    band = OKABE_ITO["bluish green"]
    for k, a in enumerate("xyz"):
        for j, (xk, which) in enumerate(panels):
            ax = fig.add_subplot(gs[k, j])
            Rr = Rb if which == "before" else Ra
            xv = pm if xk == "pressure" else tt
            ax.plot(xv, Rr[:, k], **styles[which])
            ax.axhspan(-2 * sigma_axis[k], 2 * sigma_axis[k], color=band, alpha=0.2, lw=0)
            rms = float(np.sqrt(np.mean(Rr[:, k] ** 2)))
            ax.text(0.03, 0.95, f"RMS {rms:.2f} mm", transform=ax.transAxes, va="top",
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8))
            if k == 0:
                set_title(ax, which)  # what "after" adds: the legend
            if j == 0:
                ax.set_ylabel(f"Δ{a} [mm]")
            if k == 2:
                ax.set_xlabel(fit_text("largest command [bar]" if xk == "pressure" else
                                       "time [s] (runs in sequence)", 0.75 * panel_width(ax)))
            else:
                ax.tick_params(labelbottom=False)
    handles = [Patch(color=band, alpha=0.3, label="±2σ noise floor"),
               Line2D([], [], **dict(styles["before"], ms=3, alpha=1.0), label="before: nominal model"),
               Line2D([], [], **dict(styles["after"], ms=3, alpha=1.0), label=label_after)]
    figure_legend(fig, handles, [h.get_label() for h in handles], max_cols=3)
    suptitle(fig, "Tip residual Δ = measured − model per axis, before and after\n(each panel its own scale)")
    return fig


@_styled
def candidates_figure(cands, sigma_axis):
    """Each first-round candidate effect's held-out RMSE [mm] against the nominal model and the noise floor."""
    from matplotlib.patches import Patch

    from ..report.style import DOUBLE, MEASURED, OKABE_ITO, figure_legend, new_figure, set_title

    fig = new_figure(DOUBLE, 0.2 * len(cands) + 1.5)
    ax = fig.add_subplot(1, 1, 1)
    names_c = [c["name"] for c in cands][::-1]
    vals = [c["heldout_rmse_mm"] for c in cands][::-1]
    sig = [bool(c["significant"]) for c in cands][::-1]
    ax.barh(names_c, vals, color=[MEASURED["color"] if s_ else "0.75" for s_ in sig],
            hatch=[None if s_ else "///" for s_ in sig], edgecolor="0.3", lw=0.4)
    lines = [ax.axvline(cands[0]["heldout_rmse_before_mm"], color="k", ls="--", lw=1, label="nominal model"),
             ax.axvline(math.sqrt(float(np.sum(np.asarray(sigma_axis) ** 2))), color=OKABE_ITO["bluish green"],
                        ls=":", lw=1.5, label="noise floor")]
    ax.set_xlabel("held-out RMSE with the effect added [mm]")
    ax.grid(axis="y", visible=False)
    set_title(ax, "Candidate effects (first round)")
    handles = [Patch(fc=MEASURED["color"], ec="0.3", lw=0.4, label="significant"),
               Patch(fc="0.75", ec="0.3", lw=0.4, hatch="///", label="not significant"), *lines]
    figure_legend(fig, handles, [h.get_label() for h in handles], max_cols=4)
    return fig


# =============================================================================================
# the command
# =============================================================================================
def _f(v, nd=4):
    return None if v is None or not np.isfinite(v) else float(round(float(v), nd))


def _orientation_mse_deg2(D: Data, rots: np.ndarray, rows: np.ndarray):
    if D.quat is None:
        return None
    sel = rows & np.all(np.isfinite(D.quat), axis=1) & np.all(np.isfinite(rots.reshape(D.n, 9)), axis=1)
    if sel.sum() < 10:
        return None
    Rm = quat_to_rot(D.quat[sel])
    tr = np.einsum("nji,nji->n", rots[sel], Rm)
    ang = np.degrees(np.arccos(np.clip((tr - 1) / 2, -1.0, 1.0)))
    e = np.full(D.n, np.nan)
    e[sel] = ang**2
    return e


@dataclass
class Noise:
    """The noise floor of one row's tip position: per axis [mm], where it was estimated from."""

    per_axis_mm: np.ndarray
    source: str
    rel_se: float = 0.0      # relative standard error of variance_mm2 (how well the data pin the floor down)
    samples: int = 0         # differences it was estimated from

    @property
    def variance_mm2(self) -> float:
        return float(np.sum(self.per_axis_mm**2))


@dataclass
class Round:
    """One greedy round: every candidate fitted on top of the current model, scored held out."""

    results: list          # (name, Fit, comparison) sorted by score, best first
    table: list            # the candidates as reported


class Diagnosis:
    """The state `diagnose` works on: the data, the model evaluator, the fitter, the noise floor.

    Each method is one named step of the module docstring; `diagnose()` runs them in order.
    """

    def __init__(self, data: Data, cfg_dict: dict, heldout: str):
        self.data = data
        self.cfg_dict = cfg_dict
        self.base_effects = copy.deepcopy(cfg_dict.get("effects") or {})
        self.evaluator = Evaluator(data, cfg_dict)
        self.rows = self._fit_rows()
        self.folds, self.fold_info = make_folds(data, self.rows, heldout)
        if np.unique(self.folds[self.rows]).size < 2:
            raise InputError(f"{data.source}: too few dwells or points ({int(self.rows.sum())} usable rows) "
                             "to hold any out")
        self.fitter = Fitter(self.evaluator, self.base_effects, self.rows, self.folds)
        self.noise: Noise | None = None
        self.ambiguous: list = []
        self.steps: list = []
        # a lag of the delivered pressure can be told apart from the regulators' own response only
        # when the measured pressures are the model's input
        self.lag_identifiable = data.pressure_input == "measured"
        self.unidentifiable: list = []

    # ---- step 0: which rows are fitted ----------------------------------------------------------
    def _fit_rows(self) -> np.ndarray:
        D = self.data
        rows = D.valid.copy()
        if rows.sum() > MAX_FIT_ROWS:
            every = int(math.ceil(rows.sum() / MAX_FIT_ROWS))
            keep = np.flatnonzero(rows)[::every]
            rows[:] = False
            rows[keep] = True
            D.notes.append(f"{int(D.valid.sum())} valid rows: every {every}th is fitted (the filters run on all)")
        if D.t is None or D.pressure_input != "measured":
            # no time, or no measured pressures: only the settled half of each dwell (its transients
            # cannot be modelled without t, nor told from the regulators' response without measured pressures)
            first = np.r_[0, np.flatnonzero(np.diff(D.block)) + 1]
            size = np.diff(np.r_[first, D.n])
            if np.median(size) >= 4:
                pos_in = np.arange(D.n) - np.repeat(first, size)
                rows &= pos_in >= np.repeat(size, size) / 2.0
                D.notes.append("no time column: the settled half of each dwell is fitted" if D.t is None else
                               "no measured pressures: the settled half of each dwell is fitted")
        return rows

    # ---- step 1-2: the nominal model and the noise floor ------------------------------------------
    def fit_nominal(self) -> Fit:
        nominal = self.fitter.nominal()
        residual_mm = np.where(self.rows[:, None], (self.data.pos - nominal.pred) * 1e3, np.nan)
        sigma_axis, source, count = noise_floor(self.data, residual_mm)
        robust = "trimmed" if "triplets equally spaced" in source else "mad"
        self.noise = Noise(np.maximum(sigma_axis, 1e-3), source, noise_rel_se(count, robust), int(count))
        return nominal

    def localise(self, fit: Fit) -> dict:
        return localise(self.data, fit.pred, self.noise.per_axis_mm, self.rows)

    def candidate_pool(self) -> list[str]:
        """Every effect of the registry that the data can show: time effects need dwells in time, and
        those acting on the delivered pressure (actuation_lag) measured pressures as the input."""
        unident = set(fx.of_kind("time", "pressure")) if not self.lag_identifiable else set()
        return [n for n in fx.NAMES if (fx.EFFECTS[n].kind != "time" or self.data.dynamic_ok) and n not in unident
                and fx.EFFECTS[n].usable(self.evaluator.cfg_dict, self.data.G)]

    # ---- a lag the data cannot identify ---------------------------------------------------------------
    def motion_signature(self, fit: Fit) -> np.ndarray | None:
        """(n, 3) mm: at each fitted row, the model's step of the tip from the previous dwell/point (row
        order, within a run), zero elsewhere. A lag of the delivered pressure leaves the measured tip
        behind along it; None when the data have no sequence of moves to show it."""
        D = self.data
        first = np.r_[0, np.flatnonzero(np.diff(D.block)) + 1]
        size = np.diff(np.r_[first, D.n])
        last = np.r_[first[1:] - 1, D.n - 1]
        run = np.cumsum(D.start)
        pred = fit.pred
        d = np.zeros((D.n, 3))
        for j in range(1, len(first)):
            i0, p0 = first[j], last[j - 1]
            if run[i0] != run[p0]:
                continue
            sel = np.arange(i0, i0 + size[j])
            sel = sel[self.rows[sel]]
            if sel.size == 0 or not np.all(np.isfinite(pred[p0])):
                continue
            ok = sel[np.all(np.isfinite(pred[sel]), axis=1)]
            d[ok] = (pred[ok] - pred[p0]) * 1e3
        return d if np.sum(d**2) > 0 else None

    def confounded_with_lag(self, current: Fit, fit: Fit) -> float:
        """Share (0..1) of the change a candidate makes to the fitted tips that a lag along the
        motion (a multiple of `motion_signature`) would make too; 0 when lag is identifiable."""
        if self.lag_identifiable:
            return 0.0
        d = self.motion_signature(current)
        if d is None:
            return 0.0
        delta = np.nan_to_num((fit.pred - current.pred) * 1e3)[self.rows]
        dd = d[self.rows]
        den = float(np.sum(dd**2) * np.sum(delta**2))
        return float(np.sum(dd * delta) ** 2 / den) if den > 0 else 0.0

    def set_aside_confounded(self, current: Fit, rnd: Round) -> Round:
        """The round without the significant candidates whose change is a lag's along the motion
        (CONFOUND_MIN): without measured pressures they cannot be told from an unmodelled lag of the
        delivered pressure, so they are reported as such, never named."""
        keep = []
        for n, f, m in rnd.results:
            if significant(m):
                c = self.confounded_with_lag(current, f)
                if c >= CONFOUND_MIN:
                    if not any(u["effect"] == n for u in self.unidentifiable):
                        self.unidentifiable.append({"effect": n, "like": "actuation_lag", "share": _f(c, 3),
                                                    "parameters": self.parameters_of(n, f),
                                                    "heldout_rmse_mm": _f(f.heldout_rmse_mm)})
                    continue
            keep.append((n, f, m))
        return Round(keep, rnd.table)

    def _compare(self, before: Fit, after: Fit, k_added: int) -> dict:
        D = self.data
        return compare(before.heldout, after.heldout, D.pos, self.rows, D.block, self.noise.per_axis_mm, k_added,
                       before.rss, after.rss, after.nres)

    def parameters_of(self, name: str, fit: Fit) -> dict:
        return fx.EFFECTS[name].parameters_of(fit.x[self.fitter.layout(fit.names)[0][name]])

    # ---- step 3-4: one round of candidates ------------------------------------------------------
    def at_noise_floor(self, current: Fit) -> bool:
        mse = np.mean(_sq_err_mm2(current.heldout, self.data.pos, self.rows))
        return bool(mse <= self.noise.variance_mm2 * (1 + 0.5 * S_MIN))

    def fit_candidate(self, current: Fit, name: str, first_round: bool):
        """(fit, comparison) of `name` added to `current`. After the first round a screening fit (the
        new effect alone on top of the current fit) decides whether the joint refit is worth it."""
        names = current.names + (name,)
        x0 = self.fitter.start_vector(names, current)
        if not first_round:
            screen = self.fitter.fit(names, x0, new=name, only_new=True)
            gain = (current.rss - screen.rss) / (screen.nres / 3) / self.noise.variance_mm2
            if gain < 0.5 * S_MIN:
                return screen, {"score": float(gain), "z": float("nan"), "delta_bic": float("nan"), "screened": True}
            x0 = screen.x
        fit = self.fitter.fit(names, x0, new=name if first_round else None)
        self.fitter.crossval(fit)
        return fit, self._compare(current, fit, fx.EFFECTS[name].size)

    def score_screen(self, current: Fit, pool: list[str]) -> dict:
        """Every round: {family: z} of the families of one starting point whose sensitivity at `current` the
        residual does not load on (a score test, as `residual_scores`, z < SCREEN_Z): no fit of theirs
        could lower the held-out error by the Z_MIN it takes, so they are not fitted (that keeps the
        cost of a larger vocabulary near that of its Jacobian columns)."""
        if SCREEN_Z is None:
            return {}
        from scipy.stats import chi2, norm

        F = self.fitter
        m = int(self.rows.sum())
        sig = np.tile(np.maximum(self.noise.per_axis_mm, 1e-6), m)
        r0 = current.r if current.r is not None else F.residual(current.names, current.x)[0]
        r = r0 / sig
        J0 = current.J / sig[:, None] if current.J is not None and current.J.size else None
        Q0 = np.linalg.qr(J0)[0] if J0 is not None else None
        out = {}
        for n in pool:
            s = fx.EFFECTS[n]
            if len(s.starts) != 1:  # several starting points: a nonlinear family, fitted always
                continue
            names = current.names + (n,)
            lo, hi = F.bounds(names)
            x = np.clip(np.concatenate([current.x, s.neutral()]), lo, hi)
            try:
                Jf = F.jacobian(names, x, r0, cols=np.arange(current.x.size, current.x.size + s.size)) / sig[:, None]
            except Exception:  # noqa: BLE001 - a family the model cannot evaluate here is fitted as usual
                continue
            if Q0 is not None:
                Jf = Jf - Q0 @ (Q0.T @ Jf)
            if not np.any(np.abs(Jf) > 0):
                out[n] = 0.0
                continue
            pr = Jf @ np.linalg.lstsq(Jf, r, rcond=1e-10)[0]
            z = float(norm.isf(max(chi2.sf(float(pr @ pr), s.size), 1e-300)))
            if z < SCREEN_Z:
                out[n] = z
        return out

    def not_fitted(self, current: Fit, name: str, z: float):
        """(fit, comparison) of a family screened out: `current` with it at its neutral value."""
        x = np.concatenate([current.x, fx.EFFECTS[name].neutral()])
        f = Fit(current.names + (name,), x, self.fitter.effects_of(current.names + (name,), x), current.pred,
                current.rmse_mm, current.rss, current.nres, heldout=current.heldout,
                heldout_rmse_mm=current.heldout_rmse_mm)
        return f, {"score": 0.0, "z": float("nan"), "delta_bic": float("nan"), "screened": True, "score_z": z}

    def run_round(self, current: Fit, pool: list[str], first_round: bool) -> Round:
        screened = self.score_screen(current, pool)
        results = [(n, *(self.not_fitted(current, n, screened[n]) if n in screened else
                         self.fit_candidate(current, n, first_round))) for n in pool]
        results.sort(key=lambda r: -r[2]["score"])
        table = [{"name": n, "rmse_mm": _f(f.rmse_mm), "score": _f(m["score"]),
                  "heldout_rmse_mm": _f(f.heldout_rmse_mm), "heldout_rmse_before_mm": _f(current.heldout_rmse_mm),
                  "z": _f(m["z"], 2), "z_blocks": _f(m.get("z_blocks"), 2), "delta_bic": _f(m["delta_bic"], 1),
                  "explained": _f(m.get("explained")), "significant": significant(m),
                  "parameters": self.parameters_of(n, f)}
                 for n, f, m in results]
        self.steps.append({"with": list(current.names), "candidates": table})
        return Round(results, table)

    # ---- step 5: ties, and what settles them --------------------------------------------------------
    def ties_with_best(self, rnd: Round) -> list[dict]:
        """Significant candidates that the best one does not beat significantly, each as an entry of
        `ambiguous` (settled by the measured tip orientation when the data has it and it is clear)."""
        best_n, best_f, best_m = rnd.results[0]
        entries = []
        for n, f, m in rnd.results[1:]:
            if not significant(m) or significant(self._compare(f, best_f, 0)):
                continue
            entry = {"effects": [best_n, n], "heldout_rmse_mm": [_f(best_f.heldout_rmse_mm), _f(f.heldout_rmse_mm)],
                     "scores": [_f(best_m["score"]), _f(m["score"])],
                     "parameters": [self.parameters_of(best_n, best_f), self.parameters_of(n, f)],
                     "note": fx.trade_off_note(best_n, n, self.data.G), "resolved_by": None, "chosen": best_n}
            self._settle_by_orientation(entry, best_f, f)
            entries.append(entry)
        return entries

    def _settle_by_orientation(self, entry: dict, best: Fit, other: Fit) -> None:
        D, rows = self.data, self.rows
        err_best = _orientation_mse_deg2(D, self.evaluator.predict(best.effects, rows)[1], rows)
        err_other = _orientation_mse_deg2(D, self.evaluator.predict(other.effects, rows)[1], rows)
        if err_best is None or err_other is None:
            return
        sel = np.isfinite(err_best) & np.isfinite(err_other)
        mse_best, mse_other = float(np.mean(err_best[sel])), float(np.mean(err_other[sel]))
        entry["orientation_rmse_deg"] = [_f(math.sqrt(mse_best), 3), _f(math.sqrt(mse_other), 3)]
        z = paired_z(err_other[sel] - err_best[sel], D.block[sel])
        z = z if z >= Z_MIN else -paired_z(err_best[sel] - err_other[sel], D.block[sel])
        if abs(z) >= Z_MIN and min(mse_best, mse_other) <= 0.8 * max(mse_best, mse_other):
            entry["resolved_by"] = "measured tip orientation"
            if mse_other < mse_best:
                entry["chosen"] = entry["effects"][1]

    def choose(self, rnd: Round, ties: list[dict]):
        """The fit the round adds: the best one, unless one of this round's ties was settled for another."""
        best_n = rnd.results[0][0]
        chosen = best_n
        resolved = [e for e in ties if e["effects"][0] == best_n and e["resolved_by"] and e["chosen"] != best_n]
        open_ = [e for e in ties if e["effects"][0] == best_n and not e["resolved_by"]]
        if resolved:
            chosen = resolved[0]["chosen"]
        elif open_:
            # a tie the data cannot break is not broken by the noise: the fewest parameters, then the
            # registry's order (so that a re-seeded copy of the data names the same effect)
            tied = [best_n] + [e["effects"][1] for e in open_]
            chosen = min(tied, key=lambda n: (fx.EFFECTS[n].size, fx.NAMES.index(n)))
            for e in open_:
                e["chosen"] = chosen
                e["by_rule"] = True
        name, fit, _ = next(r for r in rnd.results if r[0] == chosen)
        self.steps[-1]["added"] = name
        return fit

    def drop_redundant(self, current: Fit) -> Fit:
        """An earlier effect that the later ones make redundant is dropped."""
        for n in list(current.names[:-1]):
            rest_names = tuple(x for x in current.names if x != n)
            reduced = self.fitter.fit(rest_names, self.fitter.start_vector(rest_names, current))
            self.fitter.crossval(reduced)
            if not significant(self._compare(reduced, current, fx.EFFECTS[n].size)):
                self.steps[-1].setdefault("dropped", []).append(n)
                current = reduced
        return current

    def select(self, nominal: Fit, max_effects: int) -> Fit:
        """Greedy selection: add the best significant candidate, refit, repeat (module docstring),
        until the model holds max_effects effects (an effect dropped frees its place) or nothing helps;
        then `reconsider` the effects that pull the same way, jointly in the final model."""
        current = nominal
        for step in range(2 * max(0, int(max_effects))):
            shut = fx.excluded_by(current.names)  # one of a pair that contains the other (group_gain, regulator_gain)
            pool = [n for n in self.candidate_pool() if n not in current.names and n not in shut]
            if len(current.names) >= max_effects or not pool:
                break
            if step > 0 and current is not nominal and self.at_noise_floor(current):
                break
            rnd = self.set_aside_confounded(current, self.run_round(current, pool, first_round=step == 0))
            if not rnd.results or not significant(rnd.results[0][2]):
                break
            ties = self.ties_with_best(rnd)
            self.ambiguous += ties
            current = self.choose(rnd, ties)
            if len(current.names) >= 2:
                current = self.drop_redundant(current)
        return self.reconsider(current) if current.names else current

    def reconsider(self, current: Fit) -> Fit:
        """Each chosen effect against those that pull the same way (the registry's `alike`), judged in
        the assembled model: the alternative replaces it, the others refitted with it. A significantly
        better alternative (positions) takes its place; one the positions cannot tell apart goes to
        `ambiguous`, settled by the measured orientation when that is clear, else left open with the
        measurement that would separate them."""
        pool = set(self.candidate_pool())
        for name in list(current.names):
            if name not in current.names:
                continue
            others = [x for x in current.names if x != name]
            for alt in [a for a in fx.NAMES if a in pool and a not in current.names and fx.alike(name, a)
                        and a not in fx.excluded_by(others)]:
                names = tuple(alt if x == name else x for x in current.names)
                start = self.fitter.start_vector(names, current)
                fit = self.fitter.fit(names, start, new=alt)
                self.fitter.crossval(fit)
                k = fx.EFFECTS[alt].size - fx.EFFECTS[name].size
                if significant(self._compare(current, fit, k)):
                    self.steps.append({"with": list(current.names), "reconsidered": name, "replaced_by": alt})
                    current = fit
                    break
                if significant(self._compare(fit, current, -k)):
                    continue  # the chosen one is clearly better
                entry = {"effects": [name, alt], "heldout_rmse_mm": [_f(current.heldout_rmse_mm), _f(fit.heldout_rmse_mm)],
                         "scores": [None, None], "in_final_model": True,
                         "parameters": [self.parameters_of(name, current), self.parameters_of(alt, fit)],
                         "note": fx.trade_off_note(name, alt, self.data.G), "resolved_by": None, "chosen": name}
                self._settle_by_orientation(entry, current, fit)
                if entry["chosen"] == alt:
                    self.steps.append({"with": list(current.names), "reconsidered": name, "replaced_by": alt,
                                       "by": "measured tip orientation"})
                    current = fit
                if not any(set(e["effects"]) == {name, alt} for e in self.ambiguous):
                    self.ambiguous.append(entry)
                if entry["chosen"] == alt:
                    break
        return current

    # ---- step 6: outputs ----------------------------------------------------------------------------
    def write_refined_config(self, path, found: list[dict], nominal: Fit, after: Fit) -> str:
        import yaml

        from ..config import robot_config_from_dict

        d = copy.deepcopy(self.cfg_dict)
        eff = copy.deepcopy(self.base_effects)
        for e in found:
            eff[e["name"]] = e["parameters"]
        d["effects"] = eff
        refined = robot_config_from_dict(d, "diagnose refined config")
        wp = Path(path)
        if wp.parent and not wp.parent.exists():
            wp.parent.mkdir(parents=True, exist_ok=True)
        header = (f"# Robot config refined by `softcli diagnose` from {self.data.source}: added "
                  + ", ".join(e["name"] for e in found) + f".\n# Held-out RMSE {nominal.heldout_rmse_mm:.3f} -> "
                  f"{after.heldout_rmse_mm:.3f} mm (noise floor {math.sqrt(self.noise.variance_mm2):.3f} mm).\n")
        wp.write_text(header + yaml.safe_dump(refined.to_dict(), sort_keys=False))
        return str(wp)

    def clean_fit_noise(self, fit: Fit) -> np.ndarray:
        """Per-axis RMS [mm] of the in-sample residual of a fit, corrected for its fitted parameters:
        what the noise can be at most if that fit is the truth."""
        e = ((fit.pred - self.data.pos)[self.rows] * 1e3)
        dof = max(e.shape[0] - fit.x.size / 3.0, 1.0)
        return np.sqrt(np.sum(e**2, axis=0) / dof)

    def check_noise_floor(self, fit: Fit) -> bool:
        """Lower the noise floor to the residual of a clean fit where it is more than 10 % above it (an
        estimate from neighbouring points also counts the model's change from point to point).
        True if it was lowered (the selection then has to be made again)."""
        clean = np.maximum(self.clean_fit_noise(fit), 1e-3)
        if not np.any(self.noise.per_axis_mm > 1.1 * clean):
            return False
        self.noise = Noise(np.minimum(self.noise.per_axis_mm, clean),
                           self.noise.source + "; capped by the residual of the fitted model", self.noise.rel_se,
                           self.noise.samples)
        return True

    # ---- step 6b: where the residual points ---------------------------------------------------------
    def residual_scores(self, after: Fit) -> list[dict]:
        """A score test of the residual of `after` against every family it does not hold: the residual
        (weighted by the noise per axis) projected on the family's sensitivity at the fitted model,
        orthogonal to what the fitted parameters can already absorb. Under "the fitted model is right"
        the statistic is chi-square with as many degrees of freedom as the family has parameters;
        `share` is the part of the residual's excess over the noise that the family could remove
        (to first order), `rms_mm` that part per row. Ranked by share, best first. Besides the
        registry's families, two that point to a measurement: a lag along the motion (row order)
        when lag cannot be identified, and a drift over the rows (time, or row order)."""
        from scipy.stats import chi2, norm

        D, F = self.data, self.fitter
        rows = self.rows
        m = int(rows.sum())
        sig = np.tile(np.maximum(self.noise.per_axis_mm, 1e-6), m)
        r = (after.r if after.r is not None else F.residual(after.names, after.x)[0]) / sig
        J0 = after.J / sig[:, None] if after.J is not None and after.J.size else np.zeros((r.size, 0))
        Q0 = np.linalg.qr(J0)[0] if J0.shape[1] else np.zeros((r.size, 0))
        # the residual's excess over the noise, in noise variances (at least two standard errors of a
        # pure-noise residual's, so that a residual at the floor gives every family a share near 0)
        excess = max(float(r @ r) - (r.size - after.x.size), 2.0 * math.sqrt(2.0 * r.size))
        cols: dict = {}
        in_pool = set(self.candidate_pool())
        for n in fx.NAMES:
            if n in after.names or n not in in_pool:
                continue
            names = after.names + (n,)
            lo, hi = F.bounds(names)
            x = np.concatenate([after.x, fx.EFFECTS[n].neutral()])
            x = np.clip(x, lo, hi)
            k = fx.EFFECTS[n].size
            try:
                cols[n] = F.jacobian(names, x, r * sig, cols=np.arange(after.x.size, after.x.size + k)) / sig[:, None]
            except Exception:  # noqa: BLE001 - a family the model cannot evaluate here is not ranked
                continue
        if not self.lag_identifiable:
            d = self.motion_signature(after)
            if d is not None:
                cols["lag (measured pressures needed)"] = (d[rows]).ravel()[:, None] / sig[:, None]
        order = (D.t if D.t is not None else np.arange(D.n, dtype=float))
        run = np.cumsum(D.start)
        if D.t is not None:
            starts = {q: float(order[run == q].min()) for q in np.unique(run)}
            tt = order - np.array([starts[q] for q in run])
        else:
            tt = order
        tr = (tt - tt[rows].mean())[rows]
        if np.ptp(tr) > 0:
            cols["drift over time (tracker or rig)"] = np.kron(tr[:, None], np.eye(3)) / sig[:, None]
        out = []
        for n, Jf in cols.items():
            Jp = Jf - Q0 @ (Q0.T @ Jf) if Q0.shape[1] else Jf
            if not np.any(np.abs(Jp) > 0):
                continue
            coef = np.linalg.lstsq(Jp, r, rcond=1e-10)[0]
            pr = Jp @ coef
            stat = float(pr @ pr)
            k = Jf.shape[1]
            # z: the normal quantile of the chi-square tail probability (capped where it underflows)
            z = float(norm.isf(max(chi2.sf(stat, k), 1e-300)))
            out.append({"family": n, "dof": k, "statistic": _f(stat, 2), "z": _f(min(z, 37.0), 2),
                        "share": _f(min(max(stat - k, 0.0) / excess, 1.0), 3),
                        "rms_mm": _f(math.sqrt(float(np.sum((pr * sig) ** 2)) / m), 3),
                        "in_registry": n in fx.EFFECTS})
        out.sort(key=lambda e: (-(e["share"] or 0.0), -(e["z"] or 0.0)))
        return out

    def excess_is_real(self, after: Fit) -> bool:
        """The held-out mean square error of `after` exceeds the noise floor by more than two standard
        errors of the two (the floor's own from how many differences it came from, the error's from
        the number of rows): below that a re-seeded copy of the data could say "agrees"."""
        mse = float(np.mean(_sq_err_mm2(after.heldout, self.data.pos, self.rows)))
        m = max(int(self.rows.sum()), 1)
        se = math.sqrt(self.noise.rel_se**2 + 2.0 / (3 * m))
        return mse > self.noise.variance_mm2 * (1.0 + 2.0 * se)

    def unexplained_mm(self, after: Fit) -> float:
        mse = np.mean(_sq_err_mm2(after.heldout, self.data.pos, self.rows))
        return math.sqrt(max(mse - self.noise.variance_mm2, 0.0))


def diagnose(data_csv, robot_config_path=None, write_config=None, heldout: str = "condition",
             figures_dir=None, max_effects: int = 3) -> dict:
    """Find where the model and the measurement disagree, name the missing effect(s), add them.

    data_csv: a CSV path or a pandas DataFrame in docs/interfaces.md's measurement columns.
    robot_config_path: a robot config file, a RobotConfig, or None (configs/robot.yaml).
    write_config: where to write the refined robot config (YAML), only when an effect is found.
    heldout: "condition" (whole conditions/trajectories held out; contiguous blocks when the data has
    fewer than two) or "contiguous". figures_dir: residual figures (PNG) before and after.
    Returns docs/interfaces.md's diagnose JSON (plus noise_floor_mm, localisation, ambiguous, message, ...).
    """
    from ..config import RobotConfig, load_robot_config

    started = time.perf_counter()
    if heldout not in HELDOUT:
        raise InputError(f"heldout = {heldout!r}: allowed {', '.join(HELDOUT)}")
    cfg = robot_config_path if isinstance(robot_config_path, RobotConfig) else load_robot_config(robot_config_path)
    data = load_measurements(data_csv, len(cfg.chamber_layout()), float(cfg.robot.pressure_max_bar),
                             float(cfg.robot.length_m))
    run = Diagnosis(data, cfg.to_dict(), heldout)
    nominal = run.fit_nominal()
    final = run.select(nominal, max_effects)
    for _ in range(2):  # a noise floor above the residual of the fit skews every significance call
        if not run.check_noise_floor(final):
            break
        run.steps, run.ambiguous, run.unidentifiable = [], [], []
        final = run.select(nominal, max_effects)
    where_before = run.localise(nominal)
    run.ambiguous = _unique_ties(run.ambiguous)

    found = [{"name": n, "parameters": run.parameters_of(n, final)} for n in final.names]
    after = final if found else nominal
    where_after = run.localise(after) if found else None
    written = run.write_refined_config(write_config, found, nominal, after) if write_config is not None and found else None
    first_round = run.steps[0]["candidates"] if run.steps else []
    figures = (_figures(data, nominal.pred, after.pred, run.rows, final.names, first_round, run.noise.per_axis_mm,
                        figures_dir) if figures_dir is not None else [])
    unexplained = run.unexplained_mm(after)
    verdict = "effect" if found else "none"
    scores = run.residual_scores(after)
    nf = math.sqrt(run.noise.variance_mm2)
    real = run.excess_is_real(after)
    explanation = (("partial" if unexplained > PARTIAL_EXCESS * nf and real else "full") if found else
                   ("unexplained" if unexplained > 0.5 * nf and real else "agrees"))
    message = _message(verdict, found, nominal, after, run.noise.variance_mm2, run.ambiguous, where_before, data,
                       write_config, written, first_round, unexplained, where_after=where_after, scores=scores,
                       unidentifiable=run.unidentifiable, explanation=explanation)
    ev = run.evaluator
    return plain({
        "verdict": verdict,
        "effects": found,
        "rmse_before_mm": _f(nominal.rmse_mm),
        "rmse_after_mm": _f(after.rmse_mm),
        "heldout_rmse_before_mm": _f(nominal.heldout_rmse_mm),
        "heldout_rmse_after_mm": _f(after.heldout_rmse_mm),
        "candidates": [{k: c[k] for k in ("name", "rmse_mm", "score", "heldout_rmse_mm", "z", "delta_bic", "explained",
                                          "significant", "parameters")} for c in first_round],
        "config_written": written,
        "noise_floor_mm": _f(math.sqrt(run.noise.variance_mm2)),
        "unexplained_mm": _f(unexplained),
        "noise_per_axis_mm": [_f(s) for s in run.noise.per_axis_mm],
        "noise_source": run.noise.source,
        "noise_floor_rel_se": _f(run.noise.rel_se, 3),
        "explanation": explanation,
        "residual_scores": scores,
        "unidentifiable": run.unidentifiable,
        "lag_identifiable": bool(run.lag_identifiable),
        "ambiguous": run.ambiguous,
        "localisation": {"before": where_before, "after": where_after},
        "steps": run.steps,
        "heldout": run.fold_info,
        "rows": int(data.n), "rows_used": int(run.rows.sum()),
        "pressure_input": data.pressure_input,
        "time_effects_tried": bool(data.dynamic_ok),
        "base_effects": run.base_effects,
        "figures": figures,
        "notes": data.notes + ([f"{ev.unconverged} solves did not converge"] if ev.unconverged else []),
        "solves": int(ev.solves),
        "elapsed_s": round(time.perf_counter() - started, 2),
        "message": message,
    })


def report_text(res: dict) -> str:
    """The human-readable report of a diagnose result (what the CLI prints without --json)."""
    lines = [res["message"], ""]
    lines.append(f"noise floor {res['noise_floor_mm']} mm per sample ({res['noise_source']}); "
                 f"{res['rows_used']} of {res['rows']} rows used; input pressures: {res['pressure_input']}; "
                 f"held out by {res['heldout']['by']} ({res['heldout']['folds']} folds)")
    lines.append(f"RMSE before {res['rmse_before_mm']} mm, after {res['rmse_after_mm']} mm; held-out before "
                 f"{res['heldout_rmse_before_mm']} mm, after {res['heldout_rmse_after_mm']} mm")
    lines.append("")
    lines.append("candidates (first round, each on top of the model as configured):")
    lines.append(f"  {'effect':<20} {'parameters':<44} {'RMSE':>8} {'held-out':>9} {'score':>9} {'z':>7}  ")
    for c in res["candidates"]:
        par = ", ".join(f"{k}={v}" for k, v in c["parameters"].items())
        sc = "" if c["score"] is None else f"{c['score']:.3g}"
        z = "" if c["z"] is None else f"{c['z']:.1f}"
        lines.append(f"  {c['name']:<20} {par:<44} {c['rmse_mm'] or float('nan'):>8.3f} "
                     f"{c['heldout_rmse_mm'] if c['heldout_rmse_mm'] is not None else float('nan'):>9.3f} {sc:>9} {z:>7}"
                     f"  {'significant' if c['significant'] else ''}")
    if res["effects"]:
        lines.append("")
        lines.append("added: " + "; ".join(f"{e['name']} " + ", ".join(f"{k}={v}" for k, v in e["parameters"].items())
                                           for e in res["effects"]))
    for a in res["ambiguous"]:
        lines.append(f"ambiguous: {a['effects'][0]} vs {a['effects'][1]} (held-out {a['heldout_rmse_mm'][0]} vs "
                     f"{a['heldout_rmse_mm'][1]} mm)" + (f"; resolved by the {a['resolved_by']}: {a['chosen']}"
                                                          if a["resolved_by"] else "")
                     + (f" — {a['note']}" if a["note"] and a["note"] not in res["message"] else ""))  # each sentence once
    for u in res.get("unidentifiable") or []:
        lines.append(f"not identifiable from these data: {u['effect']} (its change of the tips is {100 * (u['share'] or 0):.0f} % "
                     f"a lag along the motion; held-out {u['heldout_rmse_mm']} mm)")
    sc = res.get("residual_scores") or []
    if sc:
        lines.append("")
        lines.append("the residual against the families not in the model (score test, ranked by the share of the "
                     "excess over the noise each could remove):")
        lines.append(f"  {'family':<34} {'share':>6} {'RMS mm':>7} {'z':>8}")
        for c in sc[:8]:
            lines.append(f"  {c['family']:<34} {100 * (c['share'] or 0):>5.0f}% {c['rms_mm'] or 0:>7.3f} {c['z'] or 0:>8.1f}")
    lines.append("where (before): " + res["localisation"]["before"]["summary"])
    if res["localisation"].get("after"):
        lines.append("where (after): " + res["localisation"]["after"]["summary"])
    if res["config_written"]:
        lines.append(f"refined config: {res['config_written']}")
    for f in res["figures"]:
        lines.append(f"figure: {f}")
    for n in res["notes"]:
        lines.append(f"note: {n}")
    return "\n".join(lines)


def _unique_ties(ambiguous: list) -> list:
    """Each pair of effects once (a pair met in several rounds or selections keeps its last entry)."""
    out: dict = {}
    for a in ambiguous:
        out[frozenset(a["effects"])] = a
    return list(out.values())


def _pointer(scores: list, G: int, unidentifiable=()) -> str | None:
    """The family or measurement the remaining residual points to (the score test's best), or None."""
    top = next((c for c in scores if (c["share"] or 0) >= 0.2 and (c["z"] or 0) >= Z_MIN), None)
    if top is None:
        return None
    share = f"{100 * top['share']:.0f} %"
    if top["family"].startswith("lag") or top["family"] in {u["effect"] for u in unidentifiable}:
        cols = ", ".join(f"p{k + 1}" for k in range(G))
        return (f"it follows the motion from point to point ({share} of it): a lag of the delivered pressure, "
                f"which only measured pressures ({cols}) can identify")
    if top["family"].startswith("drift"):
        return (f"it drifts over the data ({share} of it): a tracker or rig drift; repeating a condition at the "
                "start and the end of a session separates it from the model")
    return f"the family that could remove most of it is {top['family']} ({share} of the excess, to first order)"


def _message(verdict, eff_out, nominal, after, sigma2, ambiguous, loc, D, write_config, written, cands,
             unexplained, where_after=None, scores=(), unidentifiable=(), explanation="") -> str:
    """The verdict in sentences, each printed once."""
    nf = math.sqrt(sigma2)
    sentences: list = []

    def say(text):
        if text and text not in sentences:
            sentences.append(text)

    no_time = "" if D.dynamic_ok else (" (actuation_lag and viscoelastic_creep were not tried: they need a t column "
                                       "with dwells of several samples)")
    cols = ", ".join(f"p{k + 1}" for k in range(D.G))
    lag_note = None
    if D.pressure_input != "measured" and (D.dynamic_ok or unidentifiable):
        lag_note = (f"Without measured pressures ({cols}) a lag of the delivered pressure cannot be identified "
                    "(it cannot be told from the regulators' own response): actuation_lag is not named"
                    + (", and the settled half of each dwell is fitted" if D.dynamic_ok else "") + ".")
    if unidentifiable:
        names = [u["effect"] for u in unidentifiable]
        lst = " and ".join(names) if len(names) <= 2 else ", ".join(names[:-1]) + " and " + names[-1]
        share = max(u["share"] or 0 for u in unidentifiable)
        unident = (f"{lst} would lower the held-out error further (to {min(u['heldout_rmse_mm'] for u in unidentifiable):.3f} mm), "
                   f"but {'its' if len(names) == 1 else 'their'} change of the tips is {100 * share:.0f} % that of a lag "
                   "along the motion, so not named.")
    else:
        unident = None
    pointer = _pointer(list(scores), D.G, unidentifiable)
    if verdict == "none":
        tail = "; nothing changed" + ("; no config written" if write_config is not None else "")
        if explanation == "agrees":
            say(f"the model agrees with the measurement to the noise floor that the data shows "
                f"(held-out RMSE {nominal.heldout_rmse_mm:.3f} mm, noise floor {nf:.3f} mm); no effect of the "
                "library improves it significantly" + tail)
        else:
            best = cands[0] if cands else None
            b = (f"; the best candidate, {best['name']}, would explain {100 * max(best['explained'] or 0, 0):.0f} % of the "
                 f"excess, too little to name it") if best and not unidentifiable else ""
            say(f"the model and the measurement disagree (held-out RMSE {nominal.heldout_rmse_mm:.3f} mm, "
                f"noise floor {nf:.3f} mm; where: {loc['summary']}), but no effect of the library explains it{b}"
                + no_time + tail + ".")
            say(unident)
            say(lag_note)
            if pointer:
                say(pointer[0].upper() + pointer[1:] + ".")
        return " ".join(sentences)
    parts = []
    for e in eff_out:
        p = ", ".join(f"{k} = {v}" for k, v in e["parameters"].items())
        parts.append(f"{e['name']} ({p})")
    head = "partly explained: " if explanation == "partial" else ""
    say(f"{head}{' + '.join(parts)}; held-out RMSE {nominal.heldout_rmse_mm:.3f} -> "
        f"{after.heldout_rmse_mm:.3f} mm (noise floor {nf:.3f} mm). Where: {loc['summary']}.")
    notes_said = set()
    for a in ambiguous:
        if a["resolved_by"]:
            say(f"{a['effects'][0]} and {a['effects'][1]} fit the positions about equally; the "
                f"{a['resolved_by']} favours {a['chosen']}.")
        else:
            note = a["note"] if a["note"] and a["note"] not in notes_said else None
            notes_said.add(a["note"])
            say(f"{a['effects'][0]} and {a['effects'][1]} explain the data about equally well (held-out "
                f"{a['heldout_rmse_mm'][0]} vs {a['heldout_rmse_mm'][1]} mm), a tie: kept {a['chosen']} "
                + ("by the tie rule (fewest parameters, then the registry's order)" if a.get("by_rule") else
                   "by a small margin") + (f" — {note}" if note else "") + ".")
    say(unident)
    say(lag_note)
    if explanation == "partial":
        where = where_after["summary"] if where_after else None
        say(f"{unexplained:.2f} mm RMS of the disagreement remain unexplained{no_time}"
            + (f"; where: {where}" if where else "") + (f"; {pointer}" if pointer else "") + ".")
    if written:
        say(f"Refined config written to {written}.")
    return " ".join(sentences)
