"""Compliance control by a virtual spring at the tip (docs/model.md, "Compliance control").

Three laws share one interface, `step(p_meas, pressures_meas, t) -> pressures_cmd`:

seed      the thesis's law: F_d = K_d (p_m - p_r); dp = C_ff(P) F_d; p* = p_r - dp; P* = IK(p*).
          Its steady state has stiffness K_nat + K_d, but as an iteration it converges only while
          the spectral radius of C_ff K_d is below 1: high gains oscillate (the seed saw it).
observer  reaches K_nat + K_d for any admissible K_d: estimate the external tip force from the
          measured deflection at the *measured* pressures (Newton on forward(P, F).tip = p_m,
          the exact compliance as its Jacobian), low-pass it, and command the pose the virtual
          spring asks for under that force: P* = IK(p_r + (K_nat + K_d)^-1 F, tip load F). With
          an exact model the force estimate does not depend on the command, so there is no loop
          gain to exceed; what is left is the filter and the rig's lags. Where the spring's
          target is outside the pressures' authority (idle groups at 0 bar), IK ends at the
          nearest admissible tip in the metric |K_d| + lambda_min(K_nat) I.
adaptive  holds when the model is wrong (docs/control.md). It learns, online and inside stated
          bounds, the robot's natural compliance: the robot answers a tip load F as the model
          answers sigma F (plus a small symmetric residual), and (sigma, residual) get a
          projected, rate-limited Kalman / recursive-least-squares update from the natural
          deflection under each change of the *known* load, measured with the pressures held for
          a probe (the excitation check; a dead zone keeps noise out). A rate-limited integrator
          learns the tip offset b that the model's pressure-to-tip map misses. It commands the pose
          the spring asks for with the *estimated* stiffness, p* = p_ref + (K_hat + K_d)^-1 F,
          P* = IK_model(p* - b, tip load sigma F), so its steady state has the stiffness
          K_nat,true + K_d. Under an unknown load (interaction, contact) the offset is frozen and the
          load is estimated from the deflection (the observer's estimate while nothing is learnt).

Every law can carry a Supervisor (the run's `supervisor:` settings): it stops the run with
ControllerDiverged when the tip error grows over a window, a pressure stays pinned at a bound, an
estimate stays at its bound, or the tip sits far from the commanded spring's pose under the known
load (a steady run-away).

A gain schedule gives K_d per waypoint (region gating, e.g. softening near an obstacle). Gains
for which K_nat + K_d is not positive definite are refused, naming the smallest admissible gain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import ControllerDiverged, InfeasibleError, InputError

__all__ = ["LAWS", "natural_stiffness", "smallest_admissible_gain", "check_gains", "GainSchedule",
           "ComplianceController", "AdaptiveSettings", "SupervisorSettings", "Supervisor",
           "project_compliance"]

LAWS = ("seed", "observer", "adaptive")


def natural_stiffness(C: np.ndarray) -> np.ndarray:
    """K_nat: inverse of the symmetric translational block of the tip compliance [N/m]."""
    Cff = 0.5 * (C[:3, :3] + C[:3, :3].T)
    return np.linalg.inv(Cff)


def smallest_admissible_gain(K_nat: np.ndarray, K_d: np.ndarray, axis: int) -> float:
    """Infimum of k on `axis` (others as in K_d) for which K_nat + K_d stays positive definite."""
    def lam(k):
        K = K_d.copy()
        K[axis, axis] = k
        return np.linalg.eigvalsh(0.5 * (K_nat + K_nat.T) + K).min()

    hi = max(K_d[axis, axis], 0.0) + 1.0
    while lam(hi) <= 0:
        hi *= 2.0
    lo = hi - 1.0
    while lam(lo) > 0:
        lo = hi - 2.0 * (hi - lo)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if lam(mid) > 0:
            hi = mid
        else:
            lo = mid
    return hi


def check_gains(K_nat: np.ndarray, K_d: np.ndarray, where: str = "") -> None:
    """Refuse K_d if K_nat + K_d is not positive definite (the robot would have negative stiffness)."""
    lam = np.linalg.eigvalsh(0.5 * (K_nat + K_nat.T) + K_d)
    if lam.min() > 1e-9 * max(1.0, abs(lam).max()):
        return
    names = "xyz"
    worst = None
    for i in range(3):
        if K_d[i, i] < 0:
            k_min = smallest_admissible_gain(K_nat, K_d, i)
            if K_d[i, i] <= k_min and (worst is None or k_min - K_d[i, i] > worst[2]):
                worst = (i, k_min, k_min - K_d[i, i])
    if worst is None:
        i = int(np.argmin(np.diag(K_d)))
        worst = (i, smallest_admissible_gain(K_nat, K_d, i), 0.0)
    i, k_min = worst[0], worst[1]
    raise InputError(
        f"k_{names[i]} = {K_d[i, i]:g} N/m: K_nat + K_d is not positive definite{where} "
        f"(natural stiffness eigenvalues {', '.join(f'{x:.3g}' for x in np.linalg.eigvalsh(K_nat))} N/m); "
        f"the smallest admissible k_{names[i]} there is above {k_min:.3g} N/m")


def project_compliance(C: np.ndarray, C_model: np.ndarray, lo: float, hi: float):
    """C symmetrised, with every eigenvalue of C_model^-1/2 C C_model^-1/2 clipped into [lo, hi]:
    in every direction the compliance stays between lo and hi times the model's (so it stays
    positive definite). Returns (projected C, whether a bound was active)."""
    L = np.linalg.cholesky(0.5 * (C_model + C_model.T))
    Li = np.linalg.inv(L)
    M = Li @ (0.5 * (C + C.T)) @ Li.T
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    clipped = bool(np.any(w < lo * (1 - 1e-9)) or np.any(w > hi * (1 + 1e-9)))
    w = np.clip(w, lo, hi)
    P = L @ (V * w) @ V.T @ L.T
    return 0.5 * (P + P.T), clipped


_SYM_BASIS = []
for _i, _j in ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)):
    _S = np.zeros((3, 3))
    _S[_i, _j] = _S[_j, _i] = 1.0
    _SYM_BASIS.append(_S)


def _sym3(e) -> np.ndarray:
    """The symmetric 3x3 matrix of the six entries (xx, yy, zz, xy, xz, yz)."""
    return sum(x * S for x, S in zip(e, _SYM_BASIS))


@dataclass
class AdaptiveSettings:
    """The adaptive law's bounds and rates (docs/control.md, "The adaptive law")."""

    probe_s: float = 0.4            # pressures held after a known-load change: the natural deflection
    probe_settle_s: float = 0.05    # first part of the probe not averaged (the tip's own settling)
    pre_samples: int = 40           # settled samples before the change averaged as its baseline (at most)
    min_load_change_n: float = 0.005  # excitation: a known-load change of at least this (~0.5 g)
    dead_zone_sigma: float = 5.0    # the estimate in use takes the filter's when a probe's deflection is off its
                                    # prediction by more than this x its noise (chi^2, 3 axes) ...
    switch_sigma: float = 3.0       # ... or when the filter's compliance along the probed direction, pooled over
                                    # the probes, differs from it by more than this x its standard deviation
    compliance_ratio_min: float = 0.1   # the estimate stays within [min, max] x the model's compliance,
    compliance_ratio_max: float = 10.0  # in every direction (projection)
    max_update_ratio: float = 4.0   # one update moves C by at most this fraction of |C| (Frobenius)
    prior_rel_std: float = 1.0      # prior uncertainty of the compliance scale sigma (C = L (sigma I + E) L^T)
    residual_rel_std: float = 0.1   # ... and of each entry of the residual E (C = L (sigma I + E) L^T)
    forgetting: float = 0.8         # per probe (the compliance changes with the pose)
    offset_tau_s: float = 0.15      # time constant of the tip-offset integrator
    offset_rate_m_s: float = 0.1    # its rate limit
    offset_max_m: float = 0.03      # its bound
    offset_settle_frames: int = 3   # it integrates once the tip has settled after a new reference or a probe:
    offset_settle_mm: float = 0.6   # the means of its last two windows of this many frames this close,
    offset_settle_max_s: float = 0.4  # or this long after (an unmodelled lag's transient is not an offset)
    offset_memory_m: float = 0.002  # a reference this close to one held before (same load and estimate)
                                    # starts from the offset learnt there (a path's later laps)
    force_max_n: float = 1.0        # bound of an unknown-load estimate
    max_excursion_m: float = 0.05   # bound of the spring's excursion from the reference


@dataclass
class SupervisorSettings:
    """Divergence thresholds of the run's supervisor (the experiment's `supervisor:` mapping)."""

    enabled: bool = True
    window_s: float = 1.0           # tip error growing over this window ...
    growth_mm: float = 10.0         # ... by at least this, in each quarter of it
    oscillation_mm: float = 5.0     # mean frame-to-frame tip motion over window_s beyond this
    max_error_mm: float = 80.0      # tip error beyond this ...
    max_error_s: float = 0.25       # ... for this long
    pinned_s: float = 1.0           # a pressure at a bound for pinned_fraction of this window ...
    pinned_fraction: float = 0.5
    pinned_error_mm: float = 5.0    # ... with the tip at least this far from its goal
    estimate_bound_s: float = 1.0   # an adaptive estimate at its bound this long
    spring_error_mm: float = 20.0   # the tip this far from the commanded spring's pose under the known load,
    spring_error_s: float = 1.0     # on average over this window (a steady run-away: nothing grows or pins)


class Supervisor:
    """Watches a closed loop tick by tick and raises ControllerDiverged ("<what, numbers>").

    Tip error e = |p_meas - goal|, the goal being the tip the law aims at (the reference, or the
    virtual spring's equilibrium under the estimated load). It fires when
      - e grew over the last window_s: its means over the window's four quarters rise by at least
        growth_mm / 10 from each quarter to the next and by growth_mm in all (and at least doubled):
        a load step or a new waypoint makes a jump that then decays, and never fires it;
      - the tip moves more than oscillation_mm per frame on average over window_s (a loop in a limit
        cycle: the seed law beyond its stability limit flips between two poses every frame);
      - e > max_error_mm for max_error_s;
      - a pressure command sits at its upper bound (or at 0 bar where the reference has it above
        0.05 bar) for pinned_fraction of the last pinned_s while e averages above pinned_error_mm
        (a fraction: an oscillating loop leaves the bound for a tick now and then);
      - an estimate of the law sits at its bound for estimate_bound_s;
      - the tip is on average more than spring_error_mm from the commanded spring's pose over the
        last spring_error_s, and not closing in on it: the pose p_ref + (K_nat + K_d)^-1 F the spring
        puts the tip at under the KNOWN load F, with the stiffness the law believes (its model's; the
        adaptive law's estimate), not the law's goal under its own load estimate. The distance is
        from the segment between p_ref and that pose (a robot stiffer than believed deflects less). This is the steady run-away a
        loop that reads its model's error as a load settles into (the observer law complying with
        a phantom force up to its excursion bound, the seed law holding an offset its softening gain
        amplifies): nothing grows, nothing is pinned, the tip just sits far from where the spring
        belongs. Checked only while the load is known (ctl.spring_pose() is None under an unknown
        load: contact, a finger, which the law estimates), and paused while the adaptive law probes.
    """

    def __init__(self, settings: SupervisorSettings | None = None, pressure_max_bar: float = 2.0):
        self.s = settings or SupervisorSettings()
        self.pressure_max_bar = float(pressure_max_bar)
        self._buf = []  # (t, e_mm)
        self._large_since = None
        self._pinned = []  # (t, e_mm, per group: the bound it sits at or None)
        self._pin_counts, self._pin_esum = [], 0.0
        self._n = 0
        self._tips = []    # (t, frame-to-frame tip motion [m])
        self._jump_sum = 0.0
        self._p_last = None
        self._bound_since = {}
        self._spring, self._spring_sum = [], 0.0  # (t, tip distance from the spring's pose [mm]), their sum

    def check(self, t: float, p_meas, ctl, where: str = "") -> None:
        s = self.s
        if not s.enabled or t is None:
            return
        p_meas = np.asarray(p_meas, float)
        goal = ctl.goal_m if getattr(ctl, "goal_m", None) is not None else ctl.p_ref
        if goal is None or not np.all(np.isfinite(p_meas)):
            return
        at = f" (t = {t:.2f} s{where})"
        if getattr(ctl, "probing", False):  # the law lets the tip deflect on purpose: not an error
            self._buf.clear()
            self._pinned.clear()
            self._pin_counts[:] = [0] * len(self._pin_counts)
            self._pin_esum = 0.0
            self._tips.clear()
            self._jump_sum, self._p_last = 0.0, None
            self._large_since = None
            self._spring.clear()
            self._spring_sum = 0.0
            self._check_estimates(t, ctl, at)
            return
        e = float(np.linalg.norm(p_meas - goal)) * 1e3
        buf = self._buf
        buf.append((t, e))
        while buf and buf[0][0] < t - s.window_s:
            buf.pop(0)
        self._n += 1
        if self._n % 4 == 0 and len(buf) >= 8 and t - buf[0][0] >= 0.9 * s.window_s:  # 10 Hz is enough
            t0 = t - s.window_s
            q = [[], [], [], []]
            for ti, ei in buf:
                q[min(3, max(0, int((ti - t0) / s.window_s * 4)))].append(ei)
            if all(q):
                m = [sum(x) / len(x) for x in q]
                step = 0.1 * s.growth_mm
                if (m[3] - m[0] >= s.growth_mm and m[3] >= 2 * m[0]
                        and all(m[i + 1] - m[i] >= step for i in range(3))):
                    raise ControllerDiverged(
                        f"the tip error grew from {m[0]:.1f} to {m[3]:.1f} mm over {s.window_s:g} s{at}")
        tips = self._tips  # (t, |p - p_previous frame|), with their running sum
        if self._p_last is not None:
            tips.append((t, float(np.linalg.norm(p_meas - self._p_last))))
            self._jump_sum += tips[-1][1]
        self._p_last = p_meas
        while tips and tips[0][0] < t - s.window_s:
            self._jump_sum -= tips.pop(0)[1]
        if len(tips) >= 8 and t - tips[0][0] >= 0.85 * s.window_s:
            jump = self._jump_sum / len(tips) * 1e3
            if jump > s.oscillation_mm:
                raise ControllerDiverged(f"the loop oscillates: the tip moved {jump:.1f} mm per frame on average "
                                         f"over {s.window_s:g} s (beyond {s.oscillation_mm:g} mm){at}")
        if e > s.max_error_mm:
            if self._large_since is None:
                self._large_since = t
            if t - self._large_since >= s.max_error_s:
                raise ControllerDiverged(f"the tip is {e:.1f} mm from its goal, beyond {s.max_error_mm:g} mm "
                                         f"for {t - self._large_since:.2f} s{at}")
        else:
            self._large_since = None
        P = np.asarray(ctl.P_cmd, float).tolist()
        P_ref = getattr(ctl, "P_ref", None)
        mask = []
        for i, x in enumerate(P):
            if x >= self.pressure_max_bar - 1e-4:
                mask.append(self.pressure_max_bar)
            elif x <= 1e-4 and P_ref is not None and P_ref[i] > 0.05:
                mask.append(0.0)
            else:
                mask.append(None)
        pb, counts = self._pinned, self._pin_counts  # the window, and its per-group counts at a bound
        if len(counts) != len(mask):
            counts[:] = [0] * len(mask)
        pb.append((t, e, mask))
        self._pin_esum += e
        for i, m in enumerate(mask):
            counts[i] += m is not None
        while pb and pb[0][0] < t - s.pinned_s:
            _, e0, m0 = pb.pop(0)
            self._pin_esum -= e0
            for i, m in enumerate(m0):
                counts[i] -= m is not None
        if len(pb) >= 4 and t - pb[0][0] >= 0.9 * s.pinned_s and any(m is not None for m in mask):
            e_mean = self._pin_esum / len(pb)
            for i in range(len(P)):
                n = counts[i]
                if n >= s.pinned_fraction * len(pb) and e_mean > s.pinned_error_mm:
                    bound = next(x[2][i] for x in reversed(pb) if x[2][i] is not None)
                    raise ControllerDiverged(
                        f"pressure p{i + 1} pinned at {bound:g} bar for {100 * n / len(pb):.0f} % of the last "
                        f"{s.pinned_s:g} s with the tip {e_mean:.1f} mm from its goal on average{at}")
        self._check_estimates(t, ctl, at)
        self._check_spring(t, p_meas, ctl, at)

    def _check_spring(self, t, p_meas, ctl, at):
        """The steady run-away: the tip far from the commanded spring's pose under the known load,
        on average over spring_error_s (docs/control.md, "The supervisor")."""
        s = self.s
        pose = ctl.spring_pose() if hasattr(ctl, "spring_pose") else None
        buf = self._spring
        if pose is None:  # the load is not known: no pose to hold the tip to
            buf.clear()
            self._spring_sum = 0.0
            return
        # the distance from the segment between the reference and the spring's pose: a robot stiffer
        # than the law believes deflects less than its spring asks (short of the pose, towards the
        # reference), which is no run-away; beyond the pose or off the segment is
        d = p_meas - np.asarray(ctl.p_ref, float)
        u = np.asarray(pose, float) - np.asarray(ctl.p_ref, float)
        uu = float(u @ u)
        if uu > 1e-12:
            d = d - min(1.0, max(0.0, float(d @ u) / uu)) * u
        buf.append((t, float(np.linalg.norm(d)) * 1e3))
        self._spring_sum += buf[-1][1]
        while buf and buf[0][0] < t - s.spring_error_s:
            self._spring_sum -= buf.pop(0)[1]
        if len(buf) >= 8 and t - buf[0][0] >= 0.9 * s.spring_error_s:
            mean = self._spring_sum / len(buf)
            if mean > s.spring_error_mm:
                # not while the tip closes in (the first approach from the vented pose under a lag):
                # the window's second half nearer by more than a tenth of the threshold
                h = len(buf) // 2
                first, second = (sum(e for _, e in buf[:h]) / h, sum(e for _, e in buf[h:]) / (len(buf) - h))
                if second >= first - 0.1 * s.spring_error_mm:
                    raise ControllerDiverged(
                        f"the tip is {mean:.1f} mm from the commanded spring's pose under the known load (or any "
                        f"pose between it and the reference) on average over the last {s.spring_error_s:g} s, "
                        f"not closing in (beyond {s.spring_error_mm:g} mm){at}")

    def _check_estimates(self, t, ctl, at):
        s = self.s
        flags = ctl.estimates_at_bound() if hasattr(ctl, "estimates_at_bound") else {}
        for k in list(self._bound_since):
            if k not in flags:
                del self._bound_since[k]
        for k, msg in flags.items():
            since = self._bound_since.setdefault(k, t)
            if t - since >= s.estimate_bound_s:
                raise ControllerDiverged(f"{msg} for {t - since:.2f} s{at}")


@dataclass
class GainSchedule:
    """K_d = diag(kx, ky, kz) [N/m] per waypoint: a default and index ranges that override it.

    `regions`: list of (first, last, (kx, ky, kz)), inclusive 0-based waypoint indices.
    """

    default: tuple = (0.0, 0.0, 0.0)
    regions: list = field(default_factory=list)

    def at(self, i: int) -> np.ndarray:
        k = self.default
        for first, last, kk in self.regions:
            if first <= i <= last:
                k = kk
        return np.diag(np.asarray(k, dtype=float))


class ComplianceController:
    """Virtual-spring stiffness control about a reference tip position, warm-started, >= 1 kHz."""

    def __init__(self, model, law: str = "observer", filter_tau_s: float = 0.15,
                 known_force=None, max_excursion_m: float = 0.03,
                 force_damping_m_per_n: float = 0.05, max_force_step_n: float = 0.05,
                 allow_unreachable: bool = False, adaptive: AdaptiveSettings | dict | None = None,
                 gain_check: str = "model"):
        if law not in LAWS:
            raise InputError(f"law = {law!r}: allowed {', '.join(LAWS)}")
        self.model = model
        self.law = law
        self.filter_tau_s = float(filter_tau_s)
        self.known_force = np.zeros(3) if known_force is None else np.asarray(known_force, float)
        self.F_hat = np.zeros(3)
        self.max_excursion_m = float(max_excursion_m)
        self.force_damping_m_per_n = float(force_damping_m_per_n)
        self.near_m = 2e-3  # mismatch below which the force estimate takes plain Gauss-Newton steps
        self.max_force_step_n = float(max_force_step_n)
        self._t_last = None
        self.p_ref = None
        # a reference out of the model's reach: hold the nearest admissible tip instead of refusing
        self.allow_unreachable = bool(allow_unreachable)
        # gains are checked on the model's K_nat ("model"), or, under the adaptive law, admitted
        # for the stiffest robot its bounds allow and checked on the measured K_nat ("measured")
        if gain_check not in ("model", "measured"):
            raise InputError(f"gain_check = {gain_check!r}: allowed model, measured")
        if gain_check == "measured" and law != "adaptive":
            raise InputError(f"gain_check = measured: only law adaptive measures the robot's stiffness (law = {law})")
        self.gain_check = gain_check
        self.goal_m = None  # the tip the law aims at now (the supervisor's reference)
        self.supervisor = None
        # adaptive law: its settings and estimates (docs/control.md)
        if isinstance(adaptive, dict):
            adaptive = AdaptiveSettings(**adaptive)
        self.adapt = adaptive or AdaptiveSettings()
        self.C_hat = None           # estimated natural compliance (symmetric 3x3) [m/N]
        self.b_hat = np.zeros(3)    # estimated tip offset the model's pressure-to-tip map misses [m]
        self.load_known = True      # every tip load is the known one (else: estimate it)
        self._load_observed = False  # observe_load called: the plan says which load is known
        self.n_updates = 0          # accepted compliance updates
        self.updates = []           # ... each: sigma after it, the load change, deflection, innovation, noise
        self.n_known_ticks = 0
        self._C_model = None
        self._theta = None          # (sigma, E): C_hat = L (sigma I + E) L^T, C_model = L L^T, projected
        self._L = None
        self._Sigma = None
        self._F_k = np.zeros(3)
        self._F_seen = None
        self._hist = []
        self._probe = None
        self._C_clipped = False
        self._gain_floored = False
        self._theta_s = None        # the filter's (sigma, E) and covariance, updated by every probe; the
        self._Sigma_s = None        # estimate in use (_theta) takes them when the evidence is significant
        self._settled = False       # the offset integrator's gate (opens once per reference / probe)
        self._settle_t0 = None
        self._recent = []           # tips since the gate closed
        self._memory = []           # (reference, known load, estimate version, offset) held before

    # ---- the known load, per tick ----------------------------------------------------------------
    def observe_load(self, force, known: bool = True) -> None:
        """The plan's tip load [N] for this tick: `known` loads (weights, pulleys) the adaptive law
        learns from; None or known=False: the load is unknown (contact, a finger) and is estimated."""
        self._load_observed = True
        if force is None or not known:  # the controller does not get to know it
            self.load_known = False
            self._F_k = np.zeros(3)
            return
        F = np.asarray(force, float)
        if F.shape == (3,) and np.all(np.isfinite(F)):
            self.load_known = True
            self._F_k = F

    def set_reference(self, p_ref, K_d, where: str = "") -> np.ndarray:
        """Aim at p_ref [m] with stiffness gains K_d (3x3 or 3 diag) [N/m]; returns the pressures."""
        K_d = np.diag(np.asarray(K_d, float)) if np.ndim(K_d) == 1 else np.asarray(K_d, float)
        ik = self.model.inverse(p_ref, tip_force=self.known_force)
        if not ik.converged:  # a warm start left far away (a wild run before): decide cold
            ik = self.model.inverse(p_ref, tip_force=self.known_force, warm=False)
        if not ik.converged and not (self.allow_unreachable and np.all(np.isfinite(ik.tip))):
            raise InfeasibleError(f"reference {np.round(np.asarray(p_ref) * 1e3, 2).tolist()} mm{where} is "
                                  f"{ik.error_m * 1e3:.2f} mm out of reach")
        if not ik.converged:  # the spring is centred where the model can be: its nearest admissible tip
            p_ref = ik.tip
        if self.law == "adaptive":
            self._remember_offset()
        fr = self.model.forward(ik.pressures_bar, tip_force=self.known_force, compliance=True)
        self.C_ref = fr.compliance
        self.K_nat = natural_stiffness(fr.compliance)
        if self.gain_check == "measured":  # admissible on some robot the bounds allow; measured at run time
            check_gains(self.K_nat / self.adapt.compliance_ratio_min, K_d, where)
        else:
            check_gains(self.K_nat, K_d, where)
        self.p_ref = np.asarray(p_ref, float)
        self.goal_m = self.p_ref.copy()
        self.K_d = K_d
        self.P_ref = ik.pressures_bar.copy()
        self.P_cmd = ik.pressures_bar.copy()
        K_sym = 0.5 * (self.K_nat + self.K_nat.T)
        self._miss_metric = np.abs(K_d) + np.linalg.eigvalsh(K_sym)[0] * np.eye(3)
        if self.law == "adaptive":
            self._adaptive_reference(fr.compliance[:3, :3], where)
            self._recall_offset()
            self._close_gate()
            self._hist = []  # the frames at another reference are no baseline here
            if self.n_known_ticks or np.any(self.F_hat):
                self._adaptive_command()  # what has been learnt carries over to the new reference
            return self.P_cmd
        self._K_total_inv = np.linalg.inv(K_sym + K_d)
        if self.law == "observer" and np.any(self.F_hat):
            self._observer_command()  # a moving reference keeps the spring's present excursion
        return self.P_cmd

    def expected_stiffness(self) -> np.ndarray:
        return 0.5 * (self.K_nat + self.K_nat.T) + self.K_d

    def step(self, p_meas, pressures_meas=None, t: float | None = None) -> np.ndarray:
        """One tick: from the measured tip (and measured pressures) to the next command [bar]."""
        p_meas = np.asarray(p_meas, float)
        if not np.all(np.isfinite(p_meas)):
            return self.P_cmd  # a flagged sample: hold the last command
        if self.law == "seed":
            return self._step_seed(p_meas)
        P_meas = self.P_cmd if pressures_meas is None else pressures_meas
        if self.law == "adaptive":
            return self._step_adaptive(p_meas, P_meas, t)
        return self._step_observer(p_meas, P_meas, t)

    def estimates_at_bound(self) -> dict:
        """The law's estimates that sit at their bounds now: {name: "<what, numbers>"}."""
        out = {}
        f_max = self.adapt.force_max_n
        n = float(np.linalg.norm(self.F_hat))
        if self.law != "seed" and n >= 0.999 * f_max:
            out["load"] = f"the tip-load estimate |F| = {n:.3g} N at its bound {f_max:g} N"
        if self.law == "adaptive":
            nb = float(np.linalg.norm(self.b_hat))
            if nb >= 0.999 * self.adapt.offset_max_m:
                out["offset"] = (f"the tip-offset estimate |b| = {nb * 1e3:.1f} mm at its bound "
                                 f"{self.adapt.offset_max_m * 1e3:g} mm")
            if self._C_clipped:
                out["compliance"] = (f"the compliance estimate at its bound ({self.adapt.compliance_ratio_min:g}-"
                                     f"{self.adapt.compliance_ratio_max:g} x the model's)")
        return out

    def spring_pose(self):
        """The tip [m] the commanded spring puts the robot at under the known load, with the
        stiffness the law believes: p_ref + (K_nat + K_d)^-1 F_known (the model's K_nat; the adaptive
        law's estimate), its excursion bounded as the law bounds its own. None before a reference,
        before the plan has said which load is known (observe_load) and while the load is unknown
        (the law estimates it: there is no pose to hold the tip to). The supervisor's steady
        run-away check measures the tip against it."""
        if self.p_ref is None or not self._load_observed or not self.load_known:
            return None
        K_inv = getattr(self, "_K_total_inv", None)
        if K_inv is None:
            return None
        dx = K_inv @ self._F_k
        n, lim = float(np.linalg.norm(dx)), (self.adapt.max_excursion_m if self.law == "adaptive"
                                             else self.max_excursion_m)
        if n > lim:
            dx = dx * (lim / n)
        return self.p_ref + dx

    def estimated_stiffness(self) -> np.ndarray:
        """K_nat as the law believes it now plus K_d (the model's, for laws that do not learn)."""
        if self.law == "adaptive" and self.C_hat is not None:
            return np.linalg.inv(self.C_hat) + self.K_d
        return self.expected_stiffness()

    # ---- adaptive law ----------------------------------------------------------------------------
    def _adaptive_reference(self, C_model, where):
        a = self.adapt
        self._C_model = 0.5 * (C_model + C_model.T)
        self._L = np.linalg.cholesky(self._C_model)
        if self._theta is None:  # C = L (sigma I + E) L^T, C_model = L L^T: a scale and a residual
            self._theta = np.zeros(7)
            self._theta[0] = 1.0
            self._Sigma = np.diag([a.prior_rel_std ** 2] + [a.residual_rel_std ** 2] * 6)
        if self._theta_s is None:
            self._theta_s, self._Sigma_s = self._theta.copy(), self._Sigma.copy()
        self._where = where
        self._compose_compliance()
        self._adaptive_gain()

    def _compose_compliance(self):
        """C_hat from (sigma, E) at the present pose's model compliance, projected into the bounds."""
        a = self.adapt
        sig = float(np.clip(self._theta[0], a.compliance_ratio_min, a.compliance_ratio_max))
        self._theta[0] = sig
        self.C_hat, clipped = project_compliance(self._L @ (sig * np.eye(3) + _sym3(self._theta[1:])) @ self._L.T,
                                                 self._C_model,
                                                 a.compliance_ratio_min, a.compliance_ratio_max)
        self._C_clipped = clipped or sig in (a.compliance_ratio_min, a.compliance_ratio_max)

    def _adaptive_gain(self):
        """(K_hat + K_d)^-1 for the spring's target; refuses a gain the measured robot does not admit."""
        K_hat = np.linalg.inv(self.C_hat)
        K_hat = 0.5 * (K_hat + K_hat.T)
        K_t = K_hat + self.K_d
        w, V = np.linalg.eigh(K_t)
        floor = 0.05 * np.linalg.eigvalsh(K_hat)[0]
        self._gain_floored = bool(w[0] < floor)
        if self._gain_floored and self.n_updates:  # the robot, as measured, does not admit K_d here
            try:
                check_gains(K_hat, self.K_d, f"{getattr(self, '_where', '')} on the robot's measured compliance")
            except InputError as e:
                raise InfeasibleError(str(e)) from None
        self._K_total_inv = (V / np.maximum(w, floor)) @ V.T

    def _residual_compliance(self) -> np.ndarray:
        """L E L^T: the part of the estimated compliance beyond the scaled model's (linear)."""
        return self._L @ _sym3(self._theta[1:]) @ self._L.T

    def _predict(self, P, F):
        """The tip the estimate predicts at pressures P under the tip load F: the model's under
        sigma F, plus the linear residual (L E L^T) F; None where the model does not converge."""
        fr = self.model.forward(P, tip_force=self._theta[0] * F) if np.any(F) else self.model.forward(P)
        if not fr.converged:
            return None
        return fr.tip + self._residual_compliance() @ F

    @property
    def probing(self) -> bool:
        """The adaptive law holds its pressures to measure a known-load change (the tip deflects
        naturally meanwhile: not an error of the loop)."""
        return self._probe is not None

    def _step_adaptive(self, p_meas, P_meas, t):
        a = self.adapt
        if not self.load_known and not self.n_known_ticks:
            # nothing known, nothing learnt: the load estimate is the observer's (exact on an exact model)
            return self._step_observer(p_meas, P_meas, t)
        dt = 1.0 / 40 if (t is None or self._t_last is None) else max(t - self._t_last, 0.0)
        if t is None:
            t = (self._t_last or 0.0) + dt
        self._t_last = t
        P = np.clip(np.asarray(P_meas, float), 0.0, self.model.pressure_max_bar)
        Fk = self._F_k
        if self.load_known:
            self.n_known_ticks += 1
            self.F_hat = np.zeros(3)
            if self._F_seen is not None and np.linalg.norm(Fk - self._F_seen) >= a.min_load_change_n:
                # the excitation: a known-load change. Hold the pressures; measure the natural deflection
                if len(self._hist) >= 2:
                    self._probe = (t, self._F_seen.copy(), np.array(self._hist), [])
                self._hist = []
            self._F_seen = Fk.copy()
            if self._probe is not None:
                t0, F0, pre, post = self._probe
                if t - t0 >= a.probe_settle_s - 1e-9:
                    post.append(np.concatenate([p_meas, P]))
                if t - t0 < a.probe_s - 1e-9:
                    return self.P_cmd
                self._probe = None
                self._learn(F0, pre, Fk, np.array(post))
                self._close_gate()  # the loop now moves the tip to the new goal: a transient again
            self._watch_settling(p_meas, t)
            if not self._settled:  # a transient: neither a baseline nor an offset
                return self._adaptive_command()
            self._hist.append(np.concatenate([p_meas, P]))
            if len(self._hist) > a.pre_samples:
                del self._hist[0]
            pred = self._predict(P, Fk)
            if pred is None:
                return self.P_cmd
            # the offset: an integrator on what the model (with the learnt compliance) misses
            db = (1.0 - math.exp(-dt / a.offset_tau_s)) * (p_meas - pred - self.b_hat)
            nd, lim = float(np.linalg.norm(db)), a.offset_rate_m_s * max(dt, 1e-3)
            if nd > lim:
                db *= lim / nd
            self.b_hat = self.b_hat + db
            nb = float(np.linalg.norm(self.b_hat))
            if nb > a.offset_max_m:
                self.b_hat *= a.offset_max_m / nb
        else:  # unknown load: the offset is frozen, the load is what the deflection says
            pred = self._predict(P, Fk + self.F_hat)
            if pred is None:
                return self.P_cmd
            F_new = self.F_hat + np.linalg.solve(self.C_hat, p_meas - pred - self.b_hat)
            n = float(np.linalg.norm(F_new))
            if n > a.force_max_n:
                F_new *= a.force_max_n / n
            k = 1.0 if self.filter_tau_s <= 0 else 1.0 - math.exp(-dt / self.filter_tau_s)
            self.F_hat = self.F_hat + k * (F_new - self.F_hat)
        return self._adaptive_command()

    # ---- the offset integrator's gate and memory
    def _close_gate(self):
        self._settled, self._settle_t0, self._recent = False, None, []

    def _watch_settling(self, p_meas, t):
        """Opens the gate once the tip has settled: the means of the last two windows of
        offset_settle_frames frames within offset_settle_mm, or offset_settle_max_s after it closed.
        Until then the tip is in a transient the model's statics do not describe (the regulators',
        or an unmodelled actuation lag), and integrating it would read the lag as an offset."""
        if self._settled:
            return
        a = self.adapt
        if self._settle_t0 is None:
            self._settle_t0 = t
        self._recent.append(np.asarray(p_meas, float))
        n = max(1, int(a.offset_settle_frames))
        if len(self._recent) > 2 * n:
            del self._recent[0]
        if len(self._recent) == 2 * n:
            w = np.array(self._recent)
            if np.linalg.norm(w[n:].mean(axis=0) - w[:n].mean(axis=0)) <= a.offset_settle_mm * 1e-3:
                self._settled = True
        if t - self._settle_t0 >= a.offset_settle_max_s - 1e-9:
            self._settled = True
        if self._settled:
            self._recent = []

    def _remember_offset(self):
        """The offset learnt at the reference being left, if the gate was open there (it is learnt)."""
        a = self.adapt
        if self.p_ref is None or not self._settled or not self.load_known or a.offset_memory_m <= 0:
            return
        # the latest visit supersedes the earlier ones there (it has learnt longer)
        self._memory = [m for m in self._memory if not self._same_place(m, self.p_ref)]
        self._memory.append((self.p_ref.copy(), self._F_k.copy(), self.n_updates, self.b_hat.copy()))
        if len(self._memory) > 400:
            del self._memory[0]

    def _same_place(self, m, p_ref) -> bool:
        q, F, version, _ = m
        return (version == self.n_updates and np.linalg.norm(F - self._F_k) < self.adapt.min_load_change_n
                and float(np.linalg.norm(q - p_ref)) <= self.adapt.offset_memory_m)

    def _recall_offset(self):
        """At a reference near one held before with the same known load and estimate, start from the
        offset learnt at the latest such visit: a bounded reset of the integrator's state
        (|b| <= offset_max_m)."""
        for m in reversed(self._memory):
            if self._same_place(m, self.p_ref):
                self.b_hat = m[3].copy()
                return

    def _learn(self, F0, pre, F1, post):
        """One projected, rate-limited recursive least-squares (Kalman) update of (sigma, E) from a
        probe: y = C phi + noise (C = L (sigma I + E) L^T), phi the known-load change, y the natural deflection."""
        a = self.adapt
        phi = F1 - F0
        if len(post) < 2 or len(pre) < 2 or np.linalg.norm(phi) < a.min_load_change_n:
            return  # not rich enough
        # pre/post rows: the measured tip and pressures. The deflection is the tip's change less what
        # the model says the (small) change of the held pressures did
        p_pre, P_pre = pre[:, :3].mean(axis=0), pre[:, 3:].mean(axis=0)
        p_post, P_post = post[:, :3].mean(axis=0), post[:, 3:].mean(axis=0)
        y = p_post - p_pre
        if np.abs(P_post - P_pre).max() > 1e-6:
            f0, f1 = self.model.forward(P_pre), self.model.forward(P_post)
            if not (f0.converged and f1.converged):
                return
            y = y - (f1.tip - f0.tip)
        R = float(np.mean(pre[:, :3].var(axis=0, ddof=1) / len(pre) + post[:, :3].var(axis=0, ddof=1) / len(post)))
        R = max(R, 1e-5 ** 2)  # a 10 um floor (a noiseless rig)
        # the robot's response to a load F is taken as the model's to sigma F (+ L E L^T F): a rod
        # whose stiffnesses are all off by one factor answers a load with the model's nonlinear
        # shape (the thesis robot's 25/50 g hanging deflections to 1 %), so sigma is the *tangent*
        # compliance ratio even from a large load step. Iterated Kalman (Gauss-Newton) steps on it,
        # with the model in the shape that matches: its pressures that hold the measured tip under sigma F0
        ik = self.model.inverse(p_pre, tip_force=self._theta_s[0] * F0)
        if not ik.converged:
            ik = self.model.inverse(p_pre, tip_force=self._theta_s[0] * F0, warm=False)
        P_h = ik.pressures_bar if ik.error_m < 2e-3 else self.P_ref

        def secant(sig):
            a0 = self.model.forward(P_h, tip_force=sig * F0)
            a1 = self.model.forward(P_h, tip_force=sig * F1)
            if not (a0.converged and a1.converged):
                return None
            return a1.tip - a0.tip

        H = np.zeros((3, 7))
        L = self._L
        for k, Sk in enumerate(_SYM_BASIS):
            H[:, 1 + k] = L @ Sk @ (L.T @ phi)
        s_now = secant(self._theta[0])
        if s_now is None:
            return
        innov = y - s_now - H[:, 1:] @ self._theta[1:]  # against the estimate in use
        if not np.all(np.isfinite(innov)):
            return
        # every probe updates the filter (theta_s, Sigma_s); the estimate in use takes the filter's
        # only when the evidence is significant: this probe alone (the dead zone on its innovation),
        # or the probes pooled (sigma_s off sigma by switch_sigma of its standard deviation)
        big = float(innov @ innov) / R >= a.dead_zone_sigma ** 2
        th0, th = self._theta_s.copy(), self._theta_s.copy()
        Sig = self._Sigma_s
        Kg = SH = None
        for _it in range(4):
            sig = th[0]
            s0 = secant(sig)
            s1 = secant(sig * 1.01)
            if s0 is None or s1 is None:
                if Kg is None:
                    return
                break
            H[:, 0] = (s1 - s0) / (0.01 * sig)
            h = s0 + H[:, 1:] @ th[1:]
            SH = Sig @ H.T
            Kg = SH @ np.linalg.inv(H @ SH + R * np.eye(3))
            th_new = th0 + Kg @ (y - h - H @ (th0 - th))
            th_new[0] = float(np.clip(th_new[0], a.compliance_ratio_min, a.compliance_ratio_max))
            done = abs(th_new[0] - th[0]) < 1e-3 * th[0]
            th = th_new
            if done:
                break
        d_theta = th - th0
        # the rate limit: one update moves C by at most max_update_ratio |C| (Frobenius)
        dC = self._L @ (d_theta[0] * np.eye(3) + _sym3(d_theta[1:])) @ self._L.T
        C_s = self._L @ (th0[0] * np.eye(3) + _sym3(th0[1:])) @ self._L.T
        nd, lim = np.linalg.norm(dC), a.max_update_ratio * np.linalg.norm(C_s)
        if nd > lim:
            d_theta *= lim / nd
        th = th0 + d_theta
        th[0] = float(np.clip(th[0], a.compliance_ratio_min, a.compliance_ratio_max))
        Sig = Sig - Kg @ SH.T  # the posterior; forgotten in part before the next probe (the pose moves)
        # the evidence: the filter's compliance along the probed direction u against the one in use, in
        # its posterior standard deviations (sigma and E are confounded along one direction; their
        # combination u^T C u = g . theta is what the probes measure)
        au = L.T @ (phi / np.linalg.norm(phi))
        g = np.array([au @ au] + [au @ Sk @ au for Sk in _SYM_BASIS])
        z = abs(g @ (th - self._theta)) / math.sqrt(max(float(g @ Sig @ g), 1e-300))
        self._theta_s, self._Sigma_s = th, 0.5 * (Sig + Sig.T) / a.forgetting
        if not (big or z >= a.switch_sigma):
            return  # the estimate in use explains the evidence within the noise: it stays
        self._theta, self._Sigma = th.copy(), self._Sigma_s.copy()
        self._compose_compliance()
        self._theta_s = self._theta.copy()  # (the projection's clip of sigma, if any)
        self.n_updates += 1
        self.updates.append({"sigma": float(self._theta[0]), "load_change_n": phi.tolist(),
                             "deflection_m": y.tolist(), "innovation_m": innov.tolist(), "noise_m": math.sqrt(R),
                             "pooled_z": float(z)})
        # the same tip explained with the new compliance
        pred = self._predict(P_post, F1)
        if pred is not None:
            self.b_hat = p_post - pred
        nb = float(np.linalg.norm(self.b_hat))
        if nb > a.offset_max_m:
            self.b_hat *= a.offset_max_m / nb
        self._adaptive_gain()

    def _adaptive_command(self):
        F = self._F_k + self.F_hat
        dx = self._K_total_inv @ F
        n, lim = np.linalg.norm(dx), self.adapt.max_excursion_m
        if n > lim:
            dx *= lim / n
        self.goal_m = self.p_ref + dx
        # the pressures at which the estimate (the model under sigma F, the residual, the offset)
        # puts the tip at the goal
        target = self.goal_m - self.b_hat - self._residual_compliance() @ F
        ik = self.model.inverse(target, tip_force=self._theta[0] * F, metric=self._miss_metric)
        if not ik.converged and ik.error_m > 1e-3:
            # out of reach: a warm start that a step of the load left in another basin (or the cold
            # retry) can end far off; start again from the pressures in effect, keep the nearer
            ik2 = self.model.inverse(target, tip_force=self._theta[0] * F, metric=self._miss_metric,
                                     guess_bar=self.P_cmd)
            if ik2.converged or ik2.error_m < ik.error_m:
                ik = ik2
        if ik.converged or ik.error_m < 0.05:
            self.P_cmd = ik.pressures_bar
        return self.P_cmd

    def _step_seed(self, p_meas):
        # its fixed point under a known load is the model's spring equilibrium: the supervisor's goal
        dx = self._K_total_inv @ self._F_k
        n = np.linalg.norm(dx)
        self.goal_m = self.p_ref + (dx if n <= self.max_excursion_m else dx * (self.max_excursion_m / n))
        fr = self.model.forward(self.P_cmd, tip_force=self.known_force, compliance=True)
        F_d = self.K_d @ (p_meas - self.p_ref)
        target = self.p_ref - fr.compliance[:3, :3] @ F_d
        ik = self.model.inverse(target, tip_force=self.known_force)
        self.P_cmd = ik.pressures_bar
        return self.P_cmd

    def estimate_force(self, p_meas, pressures, iterations: int = 3, f_max_n: float = 1.0) -> np.ndarray:
        """External tip force that explains the measured tip at these pressures (model-based).

        Gauss-Newton on forward(P, F).tip = p_meas with the exact compliance as Jacobian. Along
        the rod's axis the
        tip is about a hundred times stiffer than sideways; far from the answer (mismatch above
        2 mm) the mismatch is mostly geometric (a 50 mm sideways swing lifts the tip by 6 mm),
        and a plain step reads its axial part as a large axial force: under a sudden 20 g
        sideways load the estimate went to a near-buckling -0.9 N and IK under that force let
        the robot go. So far away the steps are damped (Levenberg-Marquardt, mu =
        force_damping_m_per_n = 0.05 m/N: the axial part gets ~1 % of a plain step, sideways
        ~95 %); near the answer they are plain, so the estimate is unbiased. Each step moves the
        predicted tip by at most 5 mm and the force by at most max_force_step_n, must lower the
        mismatch, and |F - F_known| stays below f_max_n.
        """
        F = self.known_force + self.F_hat
        P = np.clip(np.asarray(pressures, float), 0.0, self.model.pressure_max_bar)
        fr = self.model.forward(P, tip_force=F, compliance=True)
        if not fr.converged:
            return self.F_hat

        def cost(F_, tip):
            return float(np.sum((p_meas - tip) ** 2))

        J = cost(F, fr.tip)
        for _ in range(iterations):
            r = p_meas - fr.tip
            if np.linalg.norm(r) < 1e-7:
                break
            Cff = 0.5 * (fr.compliance[:3, :3] + fr.compliance[:3, :3].T)
            step_p = r * min(1.0, 5e-3 / np.linalg.norm(r))
            # far from the answer the mismatch is mostly geometric (a large sideways swing
            # lifts the tip), and an undamped step would read its part along the stiff axis as
            # an axial force: damp hard there; near it, plain Gauss-Newton
            mu2 = self.force_damping_m_per_n ** 2 if np.linalg.norm(r) > self.near_m else 0.0
            dF = np.linalg.solve(Cff @ Cff + mu2 * np.eye(3), Cff @ step_p)
            nd = np.linalg.norm(dF)
            if nd > self.max_force_step_n:
                dF *= self.max_force_step_n / nd
            for _half in range(6):
                F_try = F + dF
                n = np.linalg.norm(F_try - self.known_force)
                if n > f_max_n:
                    F_try = self.known_force + (F_try - self.known_force) * (f_max_n / n)
                ft = self.model.forward(P, tip_force=F_try, compliance=True)
                if ft.converged and cost(F_try, ft.tip) < J:
                    F, fr, J = F_try, ft, cost(F_try, ft.tip)
                    break
                dF = dF / 2
            else:
                break
        return F - self.known_force

    def _step_observer(self, p_meas, pressures, t):
        F_new = self.estimate_force(p_meas, pressures)
        if t is None or self._t_last is None or self.filter_tau_s <= 0:
            a = 1.0  # first tick, or no clock: take the estimate as it is
        else:
            a = 1.0 - math.exp(-max(t - self._t_last, 0.0) / self.filter_tau_s)
        self._t_last = t
        self.F_hat = self.F_hat + a * (F_new - self.F_hat)
        return self._observer_command()

    def _observer_command(self):
        # the virtual spring's excursion is bounded: a load beyond the robot's authority would
        # otherwise ask for a pose it cannot hold under that load, and drag it out of the workspace
        dx = self._K_total_inv @ self.F_hat
        n = np.linalg.norm(dx)
        if n > self.max_excursion_m:
            dx *= self.max_excursion_m / n
        target = self.p_ref + dx
        self.goal_m = target
        # a target outside the pressures' authority (a 0 bar group would have to go negative)
        # ends where the miss costs least in the metric |K_d| + lambda_min(K_nat) I: the axes
        # given a spring are held first, in proportion to it; no axis counts less than the
        # robot's own softest stiffness. (The energy metric K_nat + K_d would favour the stiff
        # axial direction of the rod and give up the very axis the gain was set on.)
        ik = self.model.inverse(target, tip_force=self.known_force + self.F_hat,
                                metric=self._miss_metric)
        if ik.converged or ik.error_m < 0.05:  # reached, or the nearest admissible near it
            self.P_cmd = ik.pressures_bar
        return self.P_cmd
