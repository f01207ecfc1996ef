"""The serial rig (`--rig serial`): the Aurora client and the Teensy client behind one Rig.

Three threads share the devices:
  aurora-reader    takes every tracker frame as it comes (40 Hz) into a queue, so a slow
                   consumer loses nothing and frame numbers stay contiguous;
  teensy-keepalive feeds the Teensy's watchdog (GET?, which also refreshes the measured
                   pressures) whenever the robot is pressurised and nothing else spoke to the
                   device for a third of the watchdog time, whatever the main thread is doing:
                   an operator prompt, a solver call, a numba compilation;
  main             the plan: sets pressures (SETR, or SET + GET? on 1.0 firmware, so every
                   control tick reads the regulators) and reads samples.
The Teensy client holds a lock around each exchange. A fault in either device becomes a
HardwareError in the main thread; the Rig context manager then vents.
"""
from __future__ import annotations

import collections
import gc
import inspect
import sys
import threading
import time

import numpy as np

from ..config import RigSerialConfig, load_rig_serial_config
from ..errors import DeviceTimeout, HardwareError, ProtocolError
from .aurora import AuroraClient
from .base import Load, Rig, Sample
from .teensy import ERR_UNKNOWN, TeensyClient, WatchdogVented

__all__ = ["SerialRig", "LinkedSerialRig"]

# A reading older than this is refreshed (GET?) before a sample leaves the rig: one tracker frame.
PRESSURE_FRESH_S = 0.025
# Unchanged setpoints are not resent more often than this (a 1 kHz loop would send 1000 SETs/s):
# the reading they return is then at most this old.
RESEND_S = 0.01
# A group commanded at least NO_PRESSURE_MIN_BAR for NO_PRESSURE_S that never read above 0 bar:
# the device does not report pressure (monitor outputs unwired, no supply); a closed loop on
# it would estimate forces as if the robot were limp.
NO_PRESSURE_MIN_BAR, NO_PRESSURE_S = 0.2, 2.0


def _interactive() -> bool:
    """Whether an operator can answer a prompt (stdin is a terminal). Tests monkeypatch it."""
    return sys.stdin is not None and sys.stdin.isatty()


def _ask(text: str) -> str:
    return input(text)


def freeze_heap() -> None:
    """Collect once, then move every object alive now (numba's ~10^5 compiler objects above all)
    out of the collector's reach (gc.freeze). A full collection over them stops every thread of
    the process for 0.1-1 s, so the tracker reader polled too late and lost 2-4 frames at a time
    (a 12-minute soak on a loaded machine: 1592 gaps, 6 % of the frames). Called when a real-time
    link opens, after the kernels are warm; objects made later are collected as usual."""
    gc.collect()
    gc.freeze()


class SerialRig(Rig):
    name = "serial"

    def __init__(self, cfg: RigSerialConfig | None = None):
        self.cfg = cfg if cfg is not None else load_rig_serial_config(None)
        self.n_groups = self.cfg.groups
        self.pressure_max_bar = self.cfg.pressure_max_bar
        self.aurora: AuroraClient | None = None
        self.teensy: TeensyClient | None = None
        self.load_link = None
        self._queue: collections.deque = collections.deque(maxlen=100000)  # ~40 min at 40 Hz
        self._latest: Sample | None = None
        self._cv = threading.Condition()
        self._error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._keepalive: threading.Thread | None = None
        self._t0 = time.monotonic()
        self._p_meas = np.zeros(self.n_groups)
        self._p_meas_time = -1.0  # monotonic time of the reading in _p_meas
        self._p_lock = threading.Lock()
        self._last_set: np.ndarray | None = None
        self._no_pressure_since: float | None = None
        self.reports_pressure = True
        self.load = Load()
        self.samples_received = 0
        self.keepalive_feeds = 0
        # the host's own stalls: the longest interval between two tracker frames received, and the
        # keep-alive thread's latest wake-up beyond its period (the process or its GIL was busy)
        self.max_frame_interval_s, self.keepalive_late_max_s = 0.0, 0.0
        self.watchdog_vents_seen = 0

    @classmethod
    def from_config(cls, path=None) -> "SerialRig":
        cfg = load_rig_serial_config(path)
        return (LinkedSerialRig if cfg.load_link else cls)(cfg)

    @property
    def where(self) -> str:
        return f"teensy on {self.cfg.teensy.port}"

    # ---- lifecycle -------------------------------------------------------------------------------
    def open(self) -> "SerialRig":
        c = self.cfg
        freeze_heap()
        self._t0 = time.monotonic()
        if c.load_link:
            from .loadlink import LoadLink

            self.load_link = LoadLink(c.load_link)
            self.load_link.set_load(None)
        self.teensy = TeensyClient(c.teensy.port, [c.pressure_max_bar] * c.groups, baud=c.teensy.baud,
                                   timeout_s=c.teensy.timeout_s, watchdog_ms=c.teensy.watchdog_ms,
                                   limits_field="rig-serial.pressure_max_bar",
                                   max_retries_per_s=c.teensy.max_retries_per_s).open()
        self._probe_pressure()
        kw = {}
        if "retries_per_s" in inspect.signature(AuroraClient).parameters:  # engineer B's keyword
            kw["retries_per_s"] = c.aurora.max_retries_per_s
        self.aurora = AuroraClient(c.aurora.port, baud=c.aurora.baud, timeout_s=c.aurora.timeout_s,
                                   mode=c.aurora.mode, registration=np.asarray(c.registration, float),
                                   max_missing_frames=c.aurora.max_missing_frames, **kw).open()
        self._keepalive = threading.Thread(target=self._keep_alive, name="teensy-keepalive", daemon=True)
        self._keepalive.start()
        self._thread = threading.Thread(target=self._reader, name="aurora-reader", daemon=True)
        self._thread.start()
        return self

    def _probe_pressure(self) -> None:
        """Whether GET? answers at all: a device that does not know it cannot close a loop."""
        try:
            self._store_pressures(self.teensy.measured())
        except ProtocolError as e:
            if f"ERR {ERR_UNKNOWN}" not in str(e):
                raise
            self.reports_pressure = False

    def _reader(self) -> None:
        last = None
        while not self._stop.is_set():
            try:
                frame = self.aurora.next_frame()
                now = time.monotonic()
                s = self.aurora.sample(frame, t=now - self._t0)
                if last is not None and now - last > self.max_frame_interval_s:
                    self.max_frame_interval_s = now - last
                last = now
            except BaseException as e:  # handed to the main thread, which stops the run
                if self._stop.is_set():
                    return
                self._fail(e)
                return
            with self._cv:
                self._queue.append(s)
                self._latest = s
                self.samples_received += 1
                self._cv.notify_all()

    def _keep_alive(self) -> None:
        """Feed the watchdog while pressurised, independently of the main thread."""
        t = self.teensy
        quiet_s = t.watchdog_ms / 3000.0
        period = min(quiet_s / 3, 0.05)
        woke = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            self.keepalive_late_max_s = max(self.keepalive_late_max_s, now - woke - period)
            woke = now
            try:
                if t.pressurised and time.monotonic() - t.last_exchange > quiet_s:
                    self._store_pressures(t.measured())
                    self.keepalive_feeds += 1
                if self.load_link is not None:
                    self.load_link.refresh()  # a profile's next window, once 3/4 of this one passed
            except BaseException as e:
                if self._stop.is_set() or not t.is_open:
                    return
                self._fail(e)
                return

    def _fail(self, e: BaseException) -> None:
        with self._cv:
            if self._error is None:
                self._error = e
            self._cv.notify_all()

    def vent(self) -> None:
        if self.teensy is not None and not self.teensy.vent():  # vent() itself never raises
            raise HardwareError(f"{self.where}: VENT not confirmed by the pressure controller "
                                "(its watchdog vents it within its timeout)")
        if self.load_link is not None:
            self.load_link.set_load(None)

    def close(self) -> None:
        self._stop.set()
        for th in (self._thread, self._keepalive):
            if th is not None:
                th.join(timeout=2.0)
        for dev in (self.aurora, self.teensy, self.load_link):
            if dev is not None:
                try:
                    dev.close()
                except Exception:
                    pass

    @property
    def frames_skipped(self) -> int:
        return 0 if self.aurora is None else int(self.aurora.frames_dropped)

    def io_stats(self) -> dict:
        """What the links did this session (the run records it in summary.json)."""
        t = self.teensy
        ts = dict(t.stats) if t is not None else {}
        return {
            "teensy": {"retries": t.retries if t is not None else 0,
                       "retries_per_s_allowed": self.cfg.teensy.max_retries_per_s,
                       "timeouts": ts.get("timeouts", 0), "garbled": ts.get("garbled", 0),
                       "sets": ts.get("SET", 0) + ts.get("SETR", 0), "setr": ts.get("SETR", 0),
                       "gets": ts.get("GET?", 0), "keepalive_feeds": self.keepalive_feeds,
                       "max_silence_s": round(t.max_silence_s, 4) if t is not None else None,
                       "keepalive_late_max_s": round(self.keepalive_late_max_s, 4),
                       "set_and_read": "SETR" if (t is not None and t.use_setr) else "SET+GET?"},
            "aurora": {"retries": getattr(self.aurora, "retries", None),
                       "retries_per_s_allowed": self.cfg.aurora.max_retries_per_s},
            "watchdog_vents_seen": self.watchdog_vents_seen,
            "frames_received": self.samples_received,
            "frames_skipped": self.frames_skipped,
            "max_frame_interval_s": round(self.max_frame_interval_s, 4),
        }

    def device_identity(self) -> dict:
        """Who is on the ports (after open): resume matches these, not port paths."""
        info = self.teensy.info if self.teensy is not None else None
        teensy = None if info is None else {"firmware": info.firmware, "serial": info.extra.get("sn")}
        return {"teensy": teensy, "aurora": getattr(self.aurora, "serial_number", None)}

    # ---- actuation and sensing -------------------------------------------------------------------
    def time(self) -> float:
        return time.monotonic() - self._t0

    def _raise_pending(self) -> None:
        if self._error is not None:
            e = self._error
            if isinstance(e, HardwareError):
                raise e
            raise HardwareError(f"device thread stopped: {e}") from e

    def _store_pressures(self, p) -> None:
        with self._p_lock:
            self._p_meas = np.asarray(p, float).copy()
            self._p_meas_time = time.monotonic()

    def set_pressures(self, pressures_bar) -> None:
        p = self.check_pressures(pressures_bar)
        self._raise_pending()
        now = time.monotonic()
        if (self._last_set is not None and np.array_equal(p, self._last_set)
                and now - self.teensy.last_exchange < RESEND_S and self.teensy.pressurised):
            return  # the same setpoint went out under 10 ms ago, with a reading
        try:
            sent, measured = self.teensy.set_and_read(p)
        except WatchdogVented:
            self.watchdog_vents_seen += 1
            raise
        self._last_set = p.copy()
        self._store_pressures(measured)
        self._check_reports_pressure(sent, measured, now)

    def _check_reports_pressure(self, sent, measured, now) -> None:
        """Stop a run whose regulators read 0 bar however long they are commanded."""
        if np.any(measured > 0.0) or not np.any(sent >= NO_PRESSURE_MIN_BAR):
            self._no_pressure_since = None
            return
        if self._no_pressure_since is None:
            self._no_pressure_since = now
        elif now - self._no_pressure_since > NO_PRESSURE_S:
            raise HardwareError(
                f"{self.where}: commanded up to {float(np.max(sent)):.2f} bar for {NO_PRESSURE_S:g} s but every "
                f"regulator reads 0.00 bar: the device does not report pressure (air supply off, or the "
                f"monitor outputs unwired?); a closed loop needs measured pressures")

    def measured_pressures(self) -> np.ndarray:
        self._store_pressures(self.teensy.measured())
        return self._p_meas.copy()

    def _attach(self, s: Sample) -> Sample:
        if time.monotonic() - self._p_meas_time > PRESSURE_FRESH_S:
            self.measured_pressures()
        with self._p_lock:
            s.pressures_bar = self._p_meas.copy()
        return s

    def _need_pressure(self) -> None:
        if not self.reports_pressure:
            raise HardwareError(f"{self.where}: the device does not report pressures (GET? is an unknown "
                                "command to it); a closed loop needs them: update its firmware")

    def read(self) -> Sample:
        """The next tracker sample in order (every frame once)."""
        deadline = time.monotonic() + max(1.0, 4 * self.cfg.aurora.timeout_s)
        while True:
            self._raise_pending()
            with self._cv:
                s = self._queue.popleft() if self._queue else None
                if s is None:
                    self._cv.wait(timeout=0.01)
            if s is not None:
                return self._attach(s) if self.reports_pressure else s
            if time.monotonic() > deadline:
                raise DeviceTimeout(f"aurora on {self.cfg.aurora.port}: no tracker sample for over a second")

    def latest(self) -> Sample:
        """The newest sample, without waiting once the first has arrived (fast control loops)."""
        self._raise_pending()
        self._need_pressure()
        with self._cv:
            s = self._latest
        if s is not None:
            return self._attach(s)
        return self.read()

    def fresh(self) -> list[Sample]:
        """Every sample received since the last read() or fresh(), oldest first (no waiting)."""
        self._raise_pending()
        self._need_pressure()
        with self._cv:
            got = list(self._queue)
            self._queue.clear()
        return [self._attach(s) for s in got]

    def wait(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            self._raise_pending()
            left = end - time.monotonic()
            if left <= 0:
                return
            time.sleep(min(left, 0.01))

    def set_load(self, load: Load | None) -> None:
        """Through the load link (emulators), or the operator hangs known loads: say which, and
        wait for Enter if asked. The pressures are held meanwhile (the keep-alive thread feeds the
        watchdog); the plan's next dwell re-settles before it measures."""
        self.load = load or Load()
        if self.load_link is not None:
            self.load_link.set_load(self.load, rig_t0=self._t0)
            return
        if self.load.kind == "none" or self.load.grams == 0 and self.load.kind != "profile":
            return
        what = {"pulley": f"{self.load.grams:g} g over the pulley along {self.load.direction}",
                "pulley_point": f"{self.load.grams:g} g on the string to {self.load.point_m} m",
                "hanging": f"{self.load.grams:g} g hanging from the tip",
                "profile": "perturb the tip by hand (finger) now"}.get(self.load.kind, self.load.kind)
        print(f"softcli: operator: {what}", file=sys.stderr, flush=True)
        if self.cfg.operator_prompts and _interactive():
            held = self.teensy is not None and self.teensy.pressurised
            if held:
                print("softcli: the pressures are held while you load (the watchdog is fed); "
                      "the run re-settles after Enter", file=sys.stderr, flush=True)
            _ask("press Enter when ready ")
            self._raise_pending()


class LinkedSerialRig(SerialRig):
    """The serial rig over `softcli emulate --load-link`: loads and obstacles go through the link,
    so it can also place an obstacle (rig.base.MovableObstacle). Never on hardware: a real bench
    has no such file."""

    def place_obstacle(self, centre_m, radius_m: float, height_m: float) -> None:
        self.load_link.place_obstacle(centre_m, radius_m, height_m)
