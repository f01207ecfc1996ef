"""The serial rig (`--rig serial`): the Aurora client and the Teensy client behind one Rig.

A reader thread takes every tracker frame as it comes (40 Hz) into a queue, so a slow
consumer loses nothing and frame numbers stay contiguous; the main thread owns the Teensy
(its client is not thread-safe) and keeps its watchdog fed while it waits. A fault in either
device becomes a HardwareError in the main thread; the Rig context manager then vents.
"""
from __future__ import annotations

import collections
import sys
import threading
import time

import numpy as np

from ..config import RigSerialConfig, load_rig_serial_config
from ..errors import DeviceTimeout, HardwareError
from .aurora import AuroraClient
from .base import Load, Rig, Sample
from .teensy import TeensyClient

__all__ = ["SerialRig"]


class SerialRig(Rig):
    name = "serial"

    def __init__(self, cfg: RigSerialConfig | None = None):
        self.cfg = cfg if cfg is not None else load_rig_serial_config(None)
        self.n_groups = self.cfg.groups
        self.pressure_max_bar = self.cfg.pressure_max_bar
        self.aurora: AuroraClient | None = None
        self.teensy: TeensyClient | None = None
        self._queue: collections.deque = collections.deque(maxlen=100000)  # ~40 min at 40 Hz
        self._latest: Sample | None = None
        self._cv = threading.Condition()
        self._error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = time.monotonic()
        self._p_meas = np.zeros(self.n_groups)
        self._last_cmd_time = 0.0
        self.load = Load()
        self.samples_received = 0

    @classmethod
    def from_config(cls, path=None) -> "SerialRig":
        return cls(load_rig_serial_config(path))

    # ---- lifecycle -------------------------------------------------------------------------------
    def open(self) -> "SerialRig":
        c = self.cfg
        self._t0 = time.monotonic()
        self.teensy = TeensyClient(c.teensy.port, [c.pressure_max_bar] * c.groups, baud=c.teensy.baud,
                                   timeout_s=c.teensy.timeout_s, watchdog_ms=c.teensy.watchdog_ms,
                                   limits_field="rig-serial.pressure_max_bar").open()
        self._last_cmd_time = time.monotonic()
        self.aurora = AuroraClient(c.aurora.port, baud=c.aurora.baud, timeout_s=c.aurora.timeout_s,
                                   mode=c.aurora.mode, registration=np.asarray(c.registration, float),
                                   max_missing_frames=c.aurora.max_missing_frames).open()
        self._thread = threading.Thread(target=self._reader, name="aurora-reader", daemon=True)
        self._thread.start()
        return self

    def _reader(self) -> None:
        while not self._stop.is_set():
            try:
                frame = self.aurora.next_frame()
                s = self.aurora.sample(frame, t=time.monotonic() - self._t0)
            except BaseException as e:  # handed to the main thread, which stops the run
                with self._cv:
                    self._error = e
                    self._cv.notify_all()
                return
            with self._cv:
                self._queue.append(s)
                self._latest = s
                self.samples_received += 1
                self._cv.notify_all()

    def vent(self) -> None:
        if self.teensy is not None and not self.teensy.vent():  # vent() itself never raises
            raise HardwareError("VENT not confirmed by the pressure controller "
                                "(its watchdog vents it within its timeout)")

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for dev in (self.aurora, self.teensy):
            if dev is not None:
                try:
                    dev.close()
                except Exception:
                    pass

    @property
    def frames_skipped(self) -> int:
        return 0 if self.aurora is None else int(self.aurora.frames_dropped)

    # ---- actuation and sensing -------------------------------------------------------------------
    def time(self) -> float:
        return time.monotonic() - self._t0

    def _raise_pending(self) -> None:
        if self._error is not None:
            e = self._error
            if isinstance(e, HardwareError):
                raise e
            raise HardwareError(f"tracker reader stopped: {e}") from e

    def set_pressures(self, pressures_bar) -> None:
        p = self.check_pressures(pressures_bar)
        self._raise_pending()
        self.teensy.set_pressures(p)
        self._last_cmd_time = time.monotonic()

    def measured_pressures(self) -> np.ndarray:
        self._p_meas = self.teensy.measured()
        self._last_cmd_time = time.monotonic()
        return self._p_meas.copy()

    def _attach(self, s: Sample) -> Sample:
        s.pressures_bar = self._p_meas.copy()
        return s

    def read(self) -> Sample:
        """The next tracker sample in order (every frame once)."""
        deadline = time.monotonic() + max(1.0, 4 * self.cfg.aurora.timeout_s)
        while True:
            self._raise_pending()
            with self._cv:
                if self._queue:
                    return self._attach(self._queue.popleft())
                self._cv.wait(timeout=0.01)
            self._feed_watchdog()
            if time.monotonic() > deadline:
                raise DeviceTimeout("no tracker sample for over a second")

    def latest(self) -> Sample:
        """The newest sample, without waiting once the first has arrived (fast control loops)."""
        self._raise_pending()
        with self._cv:
            if self._latest is not None:
                return self._attach(self._latest)
        return self.read()

    def fresh(self) -> list[Sample]:
        """Every sample received since the last read() or fresh(), oldest first (no waiting)."""
        self._raise_pending()
        with self._cv:
            got = list(self._queue)
            self._queue.clear()
        self._feed_watchdog()
        return [self._attach(s) for s in got]

    def _feed_watchdog(self) -> None:
        if time.monotonic() - self._last_cmd_time > self.cfg.teensy.watchdog_ms / 3000.0:
            self.measured_pressures()

    def wait(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            self._raise_pending()
            left = end - time.monotonic()
            if left <= 0:
                return
            self._feed_watchdog()
            time.sleep(min(left, 0.01))

    def set_load(self, load: Load | None) -> None:
        """The operator hangs known loads on hardware: say which, and wait for Enter if asked."""
        self.load = load or Load()
        if self.load.kind == "none" or self.load.grams == 0 and self.load.kind != "profile":
            return
        what = {"pulley": f"{self.load.grams:g} g over the pulley along {self.load.direction}",
                "pulley_point": f"{self.load.grams:g} g on the string to {self.load.point_m} m",
                "hanging": f"{self.load.grams:g} g hanging from the tip",
                "profile": "perturb the tip by hand (finger) now"}.get(self.load.kind, self.load.kind)
        print(f"softcli: operator: {what}", file=sys.stderr, flush=True)
        if self.cfg.operator_prompts and sys.stdin is not None and sys.stdin.isatty():
            input("press Enter when ready ")
