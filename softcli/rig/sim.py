"""The simulated rig (`--rig sim`, the default): a "true" robot solved with the solver core, plus
what a bench adds — regulator lag and resolution, tracker rate and noise, known loads, a movable
obstacle — and the effects of docs/interfaces.md hidden from the model under test.

Time is simulated: `wait(dt)` advances it instantly (a 25 s run takes seconds), unless
`realtime=True`, which sleeps to keep pace with the wall clock; with `clock="wall"` (the
emulators) the simulation follows the wall clock on every call. Deterministic under `seed`.

Where each hidden effect acts is what its entry in softcli.effects says:
  static   the true robot (softcli.model builds it with them);
  time     "pressure" stage: after the regulator, before the chambers (actuation_lag, a second
           first-order lag; pressure_hysteresis, a dead band after it); "deflection" stage: on the tip deflection d from the unloaded rest pose
           (viscoelastic_creep: d + fraction*z, z a first-order low-pass copy of d);
  sensor   the tracker (frame_rotation, sensor_scale, sensor_offset: p_meas = s Rz(yaw) p + offset).
A static effect that turns the robot's gravity (mount_tilt) turns the hung loads too: they hang
along the true robot's gravity vector.
The regulator's own pressure reading is its belief (lagged command), so a regulator_gain error
is hidden from the measured pressures, as it would be on a miscalibrated regulator.
"""
from __future__ import annotations

import copy
import math
import time as _time

import numpy as np

from ..config import RigSimConfig, load_rig_sim_config, load_robot_config, robot_config_from_dict
from ..errors import InfeasibleError
from ..units import G_ACC
from ..effects import Pipeline
from ..geometry import exp_so3, rot_to_quat
from ..model import RobotModel
from .base import Load, Rig, Sample

__all__ = ["SimRig", "true_robot_config"]


def true_robot_config(rig_cfg: RigSimConfig, robot_cfg=None):
    """The rig's own robot: its config file (or the given one) with the hidden static effects."""
    base = robot_cfg if robot_cfg is not None else load_robot_config(_robot_file(rig_cfg.robot))
    d = copy.deepcopy(base.to_dict())
    eff = dict(d.get("effects") or {})
    eff.update(Pipeline(rig_cfg.effects).static)
    d["effects"] = eff
    return robot_config_from_dict(d, "rig-sim true robot")


def _robot_file(name):
    """The rig config's `robot:` file: as written if it is there (absolute, or relative to the
    working directory), else the packaged file of that name (configs/robot-thesis.yaml from a
    folder outside the clone)."""
    if name is None:
        return None
    from pathlib import Path

    from ..defaults import resolve

    path = Path(name)
    if path.is_absolute() or path.is_file():
        return path
    return resolve(str(name)) or path


class SimRig(Rig):
    name = "sim"

    def __init__(self, cfg: RigSimConfig | None = None, robot_cfg=None, seed: int | None = None,
                 realtime: bool = False, clock: str = "sim"):
        self.cfg = cfg if cfg is not None else load_rig_sim_config(None)
        self.true_cfg = true_robot_config(self.cfg, robot_cfg)
        self.model = RobotModel(self.true_cfg)
        self.n_groups = self.model.n_groups
        self.pressure_max_bar = self.model.pressure_max_bar
        self.rng = np.random.default_rng(self.cfg.seed if seed is None else seed)
        self.realtime = realtime
        self.clock = clock
        # the hidden effects in the one order they act (softcli.effects.Pipeline): the static ones are
        # the true robot's (true_robot_config), the others act here
        self._fx = Pipeline(self.cfg.effects)
        # a filter without a time constant (a dead band) needs no substeps
        self._tau_act = self._fx.pressure_time_constant_s()
        ob = self.cfg.obstacle
        self.obstacle_xy = np.array(ob.centre_m, float) if ob.enabled else None
        self.load = Load()
        self.vent_count = 0
        self.contact_force = np.zeros(3)
        self._reset_state()

    def _reset_state(self):
        G = self.n_groups
        self._t = 0.0
        self._p_cmd = np.zeros(G)
        self._p_reg = np.zeros(G)
        self._p_act = np.zeros(G)
        self._filter_state = self._fx.pressure_states(G)
        self._deflection_state = self._fx.deflection_states()
        self._rest = self.model.forward(np.zeros(self.n_groups), warm=False).tip
        self._tip = self._rest.copy()
        self._end = self.model.forward(np.zeros(self.n_groups), warm=False).end
        self._R = np.eye(3)
        self._frame = -1
        self._latest: Sample | None = None
        self._wall0 = _time.monotonic()

    # ---- Rig interface ---------------------------------------------------------------------------
    def open(self) -> "SimRig":
        self._wall0 = _time.monotonic()
        return self

    def close(self) -> None:
        pass

    def vent(self) -> None:
        self._sync()
        self._p_cmd[:] = 0.0
        self.vent_count += 1

    def time(self) -> float:
        self._sync()
        return self._t

    def set_pressures(self, pressures_bar) -> None:
        p = self.check_pressures(pressures_bar)
        self._sync()
        res = self.cfg.regulator.resolution_bar
        self._p_cmd = np.round(p / res) * res if res > 0 else p.copy()

    def measured_pressures(self) -> np.ndarray:
        self._sync()
        return self._p_reg.copy()

    def set_load(self, load: Load | None) -> None:
        self._sync()
        self.load = load or Load()

    def wait(self, seconds: float) -> None:
        if seconds <= 0:
            return
        if self.clock == "wall":
            _time.sleep(seconds)
            self._sync()
            return
        self._advance(seconds)
        if self.realtime:
            lag = self._t - (_time.monotonic() - self._wall0)
            if lag > 0:
                _time.sleep(lag)

    def read(self) -> Sample:
        """Wait for the next tracker frame and return it."""
        self._sync()
        rate = self.cfg.tracker.rate_hz
        nxt = (math.floor(self._t * rate + 1e-9) + 1) / rate
        self.wait(nxt - self._t)
        s = self.latest()
        self._handed_frame = s.frame
        return s

    def latest(self) -> Sample:
        """The most recent tracker frame (no waiting): what a fast control loop sees."""
        self._sync()
        frame = int(math.floor(self._t * self.cfg.tracker.rate_hz + 1e-9))
        if self._latest is None or frame != self._frame:
            self._frame = frame
            self._latest = self._measure(frame)
        return self._latest

    # ---- the physics -----------------------------------------------------------------------------
    def _sync(self):
        if self.clock == "wall":
            dt = (_time.monotonic() - self._wall0) - self._t
            if dt > 0:
                self._advance(dt)

    def _advance(self, dt: float) -> None:
        """Regulators (and the hidden actuation lag) over dt, exactly for piecewise-constant commands."""
        tau_r, tau_a = self.cfg.regulator.tau_s, self._tau_act
        n = 1 if tau_a == 0 else max(1, int(math.ceil(dt / (0.2 * min(tau_a, tau_r or tau_a)))))
        n = min(n, 2000)  # past that the fast regulator has settled within each substep anyway
        h = dt / n
        ar = math.exp(-h / tau_r) if tau_r > 0 else 0.0
        for _ in range(n):
            self._p_reg = self._p_cmd + (self._p_reg - self._p_cmd) * ar
            self._filter_state, self._p_act = self._fx.advance_pressure(self._filter_state, self._p_reg.copy(), h)
        self._t += dt

    def delivered_pressures(self) -> np.ndarray:
        """What the chambers see (before the regulator_gain of the true robot)."""
        return np.clip(self._p_act, 0.0, self.pressure_max_bar)

    def _solve(self):
        """Quasi-static true tip under the present pressures, load and obstacle contact."""
        P = self.delivered_pressures()
        F = self._known_load(self._end)  # loads act at the rod's end p(L)
        if self.load.kind == "pulley_point":  # the direction follows the tip: a few fixed-point passes
            for _ in range(3):
                r = self.model.forward(P, tip_force=F)
                F = self._known_load(r.end)
        if self.obstacle_xy is None:
            r = self.model.forward(P, tip_force=F)
        else:
            r = self._solve_contact(P, F)
        if not r.converged and np.any(F):
            r = self.model.forward(P, tip_force=F, warm=False)  # a cold start, with load continuation
            if not r.converged:  # never a number for a load the rod cannot carry: stop the run
                what = f"{self.load.grams:g} g ({self.load.kind})" if self.load.kind != "profile" else "scripted"
                raise InfeasibleError(
                    f"the simulated robot cannot carry the tip load {what}, |F| = {np.linalg.norm(F):.3g} N, "
                    f"at p = {np.round(P, 3).tolist()} bar: its statics do not converge (residual {r.residual:.3g})")
        if not r.converged:  # keep the last good pose rather than report a wrong one
            return self._tip, self._R
        self._end = r.end
        return r.tip, r.rotation

    def _known_load(self, end: np.ndarray) -> np.ndarray:
        """The known load at the rod's end, in the true base frame: a hung weight along the true robot's
        gravity (a base-frame vector already), any other load turned from the measurement frame."""
        force = self.load.force(end, self._t, self.model.gravity_m_s2)
        return force if self.load.kind == "hanging" else self._in_base(force)

    def _in_base(self, force: np.ndarray) -> np.ndarray:
        """A known load, given (as every vector of a run) in the measurement frame, in the true base
        frame: a hidden frame_rotation turns the direction the bench meant (docs/interfaces.md)."""
        return self._fx.load_to_base(force)

    def _contact_geometry(self, r):
        """Deepest node of the outer contour inside the cylinder: (index, penetration, normal)."""
        ob, m = self.cfg.obstacle, self.model
        cl = r.centreline[:, 0:3]
        inside = (cl[:, 2] >= ob.z_top_m) & (cl[:, 2] <= ob.z_top_m + ob.height_m)
        d_xy = cl[:, :2] - self.obstacle_xy
        dist = np.hypot(d_xy[:, 0], d_xy[:, 1])
        pen = np.where(inside, m.cfg.robot.outer_radius_m + ob.radius_m - dist, -np.inf)
        k = int(np.argmax(pen))
        normal = np.zeros(3)
        normal[:2] = d_xy[k] / max(dist[k], 1e-12)
        return k, float(pen[k]), normal

    def _solve_contact(self, P, F):
        """Penalty contact of the robot's outer contour with the cylinder, then friction sliding.

        The contact is one force at the deepest node of the contour, along the outward normal.
        With the cylinder held, its size f satisfies f = k * penetration(f), found by Newton steps
        that use the tip compliance scaled to that node (a cantilever's ~ s^3). If that needs more
        than static friction (mu_s m g), the cylinder slides instead: the force drops to kinetic
        friction and the cylinder moves out along the normal until the penetration matches it.
        """
        ob, m = self.cfg.obstacle, self.model
        k_node = ob.contact_stiffness_n_m2 * m.length_m / m.steps * 4  # a few nodes share the load
        s_nodes = np.linspace(0, m.length_m, m.steps + 1)
        Fn = np.zeros((m.steps + 1, 3))
        r = m.forward(P, tip_force=F, compliance=True, centreline=True)
        f = 0.0
        k, pen, normal = self._contact_geometry(r)
        if pen <= 0:
            self.contact_force, self.contact_penetration = np.zeros(3), 0.0
            return r
        for _ in range(12):
            c_node = float(normal @ r.compliance[:3, :3] @ normal) * (s_nodes[k] / m.length_m) ** 3
            f_new = max(0.0, (pen + c_node * f) / (1.0 / k_node + c_node))
            done = abs(f_new - f) < 1e-6
            f = f_new
            Fn[:] = 0.0
            Fn[k] = f * normal
            r = m.forward(P, tip_force=F, node_forces=Fn, compliance=True, centreline=True)
            if done:
                break
            k, pen, normal = self._contact_geometry(r)
            if pen <= 0 and f == 0:
                break
        W = ob.mass_g * 1e-3 * G_ACC
        if f > ob.mu_static * W:
            f = ob.mu_kinetic * W
            Fn[:] = 0.0
            Fn[k] = f * normal
            r = m.forward(P, tip_force=F, node_forces=Fn, compliance=True, centreline=True)
            k2, pen2, normal2 = self._contact_geometry(r)
            if pen2 > f / k_node:
                self.obstacle_xy = self.obstacle_xy - (pen2 - f / k_node) * normal2[:2]
        self.contact_force = Fn.sum(axis=0)
        self.contact_penetration = f / k_node
        return r

    def _measure(self, frame: int) -> Sample:
        tip, R = self._solve()
        dt = self._t - getattr(self, "_t_meas", 0.0)
        self._t_meas = self._t
        self._tip, self._R = tip, R
        if self._fx.deflection:
            self._deflection_state, d = self._fx.advance_deflection(self._deflection_state, tip - self._rest, dt)
            tip = self._rest + d
        pos, Rm = self._fx.measured(tip, R)
        tr = self.cfg.tracker
        pos = pos + self.rng.normal(0.0, tr.noise_mm * 1e-3, 3)
        Rm = Rm @ exp_so3(self.rng.normal(0.0, math.radians(tr.noise_deg), 3))
        valid = not (tr.dropout > 0 and self.rng.random() < tr.dropout)
        if not valid:
            pos = np.full(3, np.nan)
        return Sample(t=self._t, position=pos, quaternion=rot_to_quat(Rm), valid=valid, frame=frame,
                      rms_mm=tr.noise_mm, pressures_bar=self._p_reg.copy(),
                      flags="" if valid else "missing")

    def place_obstacle(self, centre_m, radius_m: float, height_m: float) -> None:
        """Put the cylinder (back) at a known place for the next condition (avoidance runs)."""
        ob = self.cfg.obstacle
        ob.enabled, ob.centre_m, ob.radius_m, ob.height_m = True, list(centre_m), float(radius_m), float(height_m)
        self.obstacle_xy = np.array(centre_m, float)
        self.contact_force = np.zeros(3)
        self.contact_penetration = 0.0

    # ---- what the run logs about the rig -------------------------------------------------------
    def truth(self) -> dict:
        """Ground truth a simulation can log beside the measurement (never used by controllers)."""
        return {"x_true": self._tip[0], "y_true": self._tip[1], "z_true": self._tip[2],
                "obstacle_x": np.nan if self.obstacle_xy is None else self.obstacle_xy[0],
                "obstacle_y": np.nan if self.obstacle_xy is None else self.obstacle_xy[1],
                "contact_n": float(np.linalg.norm(self.contact_force)),
                "penetration_mm": getattr(self, "contact_penetration", 0.0) * 1e3}
