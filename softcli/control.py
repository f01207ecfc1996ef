"""Compliance control by a virtual spring at the tip (MODEL.md, "Compliance control").

Two laws share one interface, `step(p_meas, pressures_meas) -> pressures_cmd`:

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

A gain schedule gives K_d per waypoint (region gating, e.g. softening near an obstacle). Gains
for which K_nat + K_d is not positive definite are refused, naming the smallest admissible gain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import InfeasibleError, InputError

__all__ = ["LAWS", "natural_stiffness", "smallest_admissible_gain", "check_gains", "GainSchedule",
           "ComplianceController"]

LAWS = ("seed", "observer")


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
                 allow_unreachable: bool = False):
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
        fr = self.model.forward(ik.pressures_bar, tip_force=self.known_force, compliance=True)
        self.C_ref = fr.compliance
        self.K_nat = natural_stiffness(fr.compliance)
        check_gains(self.K_nat, K_d, where)
        self.p_ref = np.asarray(p_ref, float)
        self.K_d = K_d
        self.P_ref = ik.pressures_bar.copy()
        self.P_cmd = ik.pressures_bar.copy()
        K_sym = 0.5 * (self.K_nat + self.K_nat.T)
        self._K_total_inv = np.linalg.inv(K_sym + K_d)
        self._miss_metric = np.abs(K_d) + np.linalg.eigvalsh(K_sym)[0] * np.eye(3)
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
        return self._step_observer(p_meas, self.P_cmd if pressures_meas is None else pressures_meas, t)

    def _step_seed(self, p_meas):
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
