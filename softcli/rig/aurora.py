"""Client for the NDI Aurora electromagnetic tracker over a serial port, and the tracker-to-base
registration.

The tracker is polled (TX or BX request, one reply): `next_frame()` polls until the tracker's frame
number changes, so a caller looping at the tracker's 40 Hz gets every frame exactly once and never
the same frame twice. Faults surface as the typed errors of softcli.errors so that a SerialRig can
vent and stop: a reply that fails its CRC or says ERRORxx -> ProtocolError; no reply in time ->
DeviceTimeout; the port failing or vanishing -> DeviceLost; the tool missing for too many frames
-> ToolMissing. A single missing or out-of-volume frame is a flagged reading, not an error.

Positions leave this module in metres, in the robot base frame (`to_base`, `sample`); the
tracker's millimetres stay in ToolReading.position_mm.
"""
from __future__ import annotations

import contextlib
import math
import time
from typing import NamedTuple

import numpy as np
import serial

from ..errors import DeviceLost, DeviceTimeout, InputError, ProtocolError, ToolMissing
from . import ndi
from .base import Sample
from .ndi import ToolReading, TrackingFrame

try:  # pyserial lets termios.error (not an OSError) through from tcflush on a vanished pty
    from termios import error as _TermiosError
except ImportError:  # not POSIX
    _TermiosError = OSError

INIT_SETTLE_S = 0.1  # ndicapi pauses 100 ms after INIT and after COMM before the next command
BREAK_S = 0.25  # a serial break resets the tracker to 9600 baud; it answers RESET
MIN_FRAME_WAIT_S = 0.1  # next_frame waits at least this (4 Aurora frames) for a new frame number
_FRAME_MODULUS = 1 << 32


class AuroraClient:
    """One Aurora on one serial port. Use as a context manager, or open() ... close().

    mode "tx" polls text replies (0.01 mm, 1e-4 resolution); "bx" binary float32 replies (shorter
    and exact). reply_option 0x0801 also reports poses that are out of volume (still flagged).
    registration: 4x4 homogeneous transform, tracker frame -> robot base frame, translation in m.
    """

    def __init__(self, port: str, baud: int = 115200, timeout_s: float = 0.5, mode: str = "tx",
                 registration=None, max_missing_frames: int = 20, poll_interval_s: float = 0.002,
                 reply_option: int = ndi.REPLY_TRANSFORMS):
        _check_mode(mode)
        ndi.comm_command(baud)  # validates baud
        if reply_option not in (ndi.REPLY_TRANSFORMS, ndi.REPLY_TRANSFORMS | ndi.REPLY_ALL_TRANSFORMS):
            raise InputError(f"Aurora reply_option = {reply_option:#06x}: allowed 0x0001, 0x0801")
        if not timeout_s > 0 or max_missing_frames < 0:
            raise InputError("Aurora timeout_s must be > 0 and max_missing_frames >= 0")
        self.port, self.baud, self.timeout_s, self.mode = port, baud, float(timeout_s), mode
        self.max_missing_frames = int(max_missing_frames)
        self.poll_interval_s = float(poll_interval_s)
        self.reply_option = reply_option
        self.registration = _as_transform(np.eye(4) if registration is None else registration)
        self._q_registration = _matrix_to_quaternion(self.registration[:3, :3])
        self.handles: list[int] = []  # enabled port handles, from PHSR:04 at open()
        self.warnings: list[str] = []  # WARNINGxx replies during bring-up, kept for the run log
        self.frames_dropped = 0  # frames the tracker made that next_frame() never saw
        self.tracking = False
        self._serial: serial.Serial | None = None
        self._last_frame: int | None = None
        self._missing_run: dict[int, int] = {}

    # ---- lifecycle ----------------------------------------------------------------------------
    def open(self) -> "AuroraClient":
        """INIT at 9600 8N1 (break and retry once), COMM to `baud`, PINIT/PENA every tool, TSTART."""
        self._last_frame, self.frames_dropped, self.warnings = None, 0, []
        try:
            with self._io("open"):
                self._serial = serial.Serial(self.port, 9600, bytesize=8, parity="N", stopbits=1,
                                             timeout=self.timeout_s, write_timeout=self.timeout_s,
                                             exclusive=True)
            self._initialise()
            self._expect_okay(ndi.comm_command(self.baud))
            time.sleep(INIT_SETTLE_S)
            with self._io("switch baud"):
                self._serial.baudrate = self.baud
            self._enable_tools()
            self._expect_okay("TSTART:")
            self.tracking = True
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """TSTOP, COMM back to 9600 (so the next open needs no break), close. Never raises."""
        if self._serial is None:
            return
        try:
            if self.tracking:
                self.tracking = False
                self.command("TSTOP:")
            self.command(ndi.comm_command(9600))
        except Exception:  # a dead or stalled port: closing is all that is left to do
            pass
        finally:
            ser, self._serial = self._serial, None
            with contextlib.suppress(Exception):
                ser.close()

    def __enter__(self) -> "AuroraClient":
        """Opens unless already open, so `with AuroraClient(...).open() as c:` works too."""
        return self if self._serial is not None else self.open()

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    # ---- commands -----------------------------------------------------------------------------
    def command(self, cmd: str) -> str:
        """Send one text command (CRC added) and return the checked reply text without its CRC."""
        self._send(cmd)
        return ndi.check_reply(self._read_text())

    def _expect_okay(self, cmd: str) -> None:
        reply = self.command(cmd)
        if reply.startswith("WARNING"):
            self.warnings.append(f"{cmd} -> {reply}")
        elif reply != "OKAY":
            raise ProtocolError(f"Aurora {cmd}: expected OKAY, got {reply[:40]!r}")

    def _initialise(self) -> None:
        """INIT; if it fails (e.g. the tracker is still at another session's baud), break and retry."""
        try:
            self._expect_okay("INIT:")
        except (DeviceTimeout, ProtocolError):
            self._reset_by_break()
            self._expect_okay("INIT:")
        time.sleep(INIT_SETTLE_S)

    def _reset_by_break(self) -> None:
        """Serial break at 9600: the tracker resets and answers RESET (a pty passes no break, so an
        absent answer is tolerated and the INIT retry decides)."""
        with self._io("serial break"):
            self._serial.baudrate = 9600
            self._serial.reset_input_buffer()
            self._serial.send_break(BREAK_S)
        with contextlib.suppress(DeviceTimeout, ProtocolError):
            ndi.check_reply(self._read_text())
        time.sleep(INIT_SETTLE_S)

    def _handles(self, which: str) -> list[int]:
        return [h for h, _ in ndi.parse_phsr(self.command(f"PHSR:{which}"))]

    def _enable_tools(self) -> None:
        """Free stale handles, PINIT until no uninitialised handle is left (PINIT can reveal new
        handles, e.g. a split 5-DOF tool), PENA dynamic, and keep the enabled list."""
        for h in self._handles("01"):
            self._expect_okay(f"PHF:{h:02X}")
        for _ in range(4):
            fresh = self._handles("02")
            if not fresh:
                break
            for h in fresh:
                self._expect_okay(f"PINIT:{h:02X}")
        for h in self._handles("03"):
            self._expect_okay(f"PENA:{h:02X}D")
        self.handles = self._handles("04")
        if not self.handles:
            raise ToolMissing(f"Aurora on {self.port}: no tool enabled (is a sensor plugged in?)")
        self._missing_run = {h: 0 for h in self.handles}

    # ---- tracking -----------------------------------------------------------------------------
    def poll(self, mode: str | None = None) -> TrackingFrame:
        """One TX or BX request: the tracker's latest frame, whether or not it is new."""
        mode = _check_mode(mode or self.mode)
        cmd = f"{mode.upper()}:{self.reply_option:04X}"
        self._send(cmd)
        if mode == "bx":
            return ndi.parse_bx(self._read_binary())
        return ndi.parse_tx(ndi.check_reply(self._read_text()))

    def read(self) -> list[ToolReading]:
        """The readings of the latest frame (no waiting, no missing-frame accounting)."""
        return list(self.poll().tools)

    def next_frame(self) -> TrackingFrame:
        """Poll until the frame number changes; return that frame. ToolMissing once a tool has not
        been usable for more than max_missing_frames consecutive frames."""
        wait_s = max(self.timeout_s, MIN_FRAME_WAIT_S)
        deadline = time.monotonic() + wait_s
        while True:
            frame = self.poll()
            if self._is_new(frame.frame):
                break
            if time.monotonic() > deadline:
                raise DeviceTimeout(f"Aurora on {self.port}: frame number stuck at {frame.frame} "
                                    f"for {wait_s:g} s")
            time.sleep(self.poll_interval_s)
        self._count_missing(frame)
        return frame

    def _is_new(self, number: int) -> bool:
        """Frame numbers wrap at 2^32; count the frames skipped since the last one seen."""
        if self._last_frame is None:
            self._last_frame = number
            return True
        step = (number - self._last_frame) % _FRAME_MODULUS
        if step == 0 or step >= _FRAME_MODULUS // 2:
            return False
        self.frames_dropped += step - 1
        self._last_frame = number
        return True

    def _count_missing(self, frame: TrackingFrame) -> None:
        for h in self.handles:
            reading = frame.tool(h)
            run = 0 if reading is not None and reading.ok else self._missing_run.get(h, 0) + 1
            self._missing_run[h] = run
            if run > self.max_missing_frames:
                why = "absent from the reply" if reading is None else _flags(reading)
                raise ToolMissing(f"Aurora tool {h:02X}: {why} for {run} consecutive frames "
                                  f"(max_missing_frames = {self.max_missing_frames})")

    # ---- frames -------------------------------------------------------------------------------
    def to_base(self, reading: ToolReading) -> tuple[np.ndarray, np.ndarray]:
        """(position [m], quaternion w,x,y,z) of a reading in the robot base frame."""
        if reading.position_mm is None or reading.quaternion is None:
            raise ToolMissing(f"Aurora tool {reading.handle:02X} is {reading.status}: no pose to convert")
        R, t = self.registration[:3, :3], self.registration[:3, 3]
        position = R @ (reading.position_mm * 1e-3) + t
        q = _quaternion_multiply(self._q_registration, reading.quaternion / np.linalg.norm(reading.quaternion))
        return position, q * (1.0 if q[0] >= 0 else -1.0)

    def sample(self, frame: TrackingFrame, t: float, handle: int | None = None) -> Sample:
        """A rig Sample (base frame, SI) of one tool in `frame`; invalid and flagged if not ok.

        An out-of-volume pose (reply_option 0x0801) keeps its numbers but is still invalid.
        """
        handle = self.handles[0] if handle is None else handle
        reading = frame.tool(handle)
        if reading is None:
            return Sample(t=t, position=np.full(3, math.nan), quaternion=np.full(4, math.nan), valid=False,
                          frame=frame.frame, flags=f"tool {handle:02X} absent")
        if reading.position_mm is None:
            position, q = np.full(3, math.nan), np.full(4, math.nan)
        else:
            position, q = self.to_base(reading)
        return Sample(t=t, position=position, quaternion=q, valid=reading.ok, frame=reading.frame,
                      rms_mm=reading.rms_mm, flags=_flags(reading))

    # ---- serial I/O ---------------------------------------------------------------------------
    @contextlib.contextmanager
    def _io(self, what: str):
        """Map pyserial's and the OS's failures to the rig's typed errors."""
        try:
            yield
        except serial.SerialTimeoutException as e:
            raise DeviceTimeout(f"Aurora on {self.port}: {what}: write timed out") from e
        except (serial.SerialException, OSError, _TermiosError) as e:
            raise DeviceLost(f"Aurora on {self.port}: {what}: {e}") from e

    def _send(self, cmd: str) -> None:
        """Drop stale input (a late or partial reply of a failed command), then send."""
        if self._serial is None:
            raise DeviceLost(f"Aurora on {self.port}: port is not open")
        with self._io(f"send {cmd}"):
            self._serial.reset_input_buffer()
            self._serial.write(ndi.frame_command(cmd))

    def _read_text(self) -> bytes:
        """Bytes up to and including CR, within timeout_s (chunked: pyserial's read_until reads 1 byte
        per call)."""
        deadline = time.monotonic() + self.timeout_s
        buf = bytearray()
        with self._io("read"):
            while not buf.endswith(b"\r"):
                chunk = self._serial.read(max(1, self._serial.in_waiting))
                buf += chunk
                if not chunk or time.monotonic() > deadline:
                    raise DeviceTimeout(f"Aurora on {self.port}: no complete reply within "
                                        f"{self.timeout_s:g} s (got {bytes(buf[:24])!r})")
        return bytes(buf)

    def _read_exact(self, n: int) -> bytes:
        with self._io("read"):
            data = self._serial.read(n)
        if len(data) < n:
            raise DeviceTimeout(f"Aurora on {self.port}: BX reply incomplete after {self.timeout_s:g} s "
                                f"({len(data)} of {n} bytes)")
        return data

    def _read_binary(self) -> bytes:
        """A BX reply: the 6-byte header says how much follows; an ERRORxx text reply ends at CR."""
        header = self._read_exact(6)
        if header.startswith(b"ERROR"):
            return header + self._read_text()
        return header + self._read_exact(ndi.bx_body_length(header) + 2)


# ---- registration ---------------------------------------------------------------------------
class RegistrationFit(NamedTuple):
    """`transform` (4x4, tracker -> base, m) and the RMS of the point residuals [m]."""

    transform: np.ndarray
    rms_m: float


def fit_registration(points_tracker_mm, points_base_m) -> RegistrationFit:
    """Least-squares rigid transform (Kabsch/Horn, SVD) taking tracker points to base points.

    Measure it by recording the settled tip at N >= 3 robot poses whose base-frame tip positions are
    known (spread them out; 3 collinear points do not fix a rotation), then fit.
    """
    a = np.asarray(points_tracker_mm, dtype=float) * 1e-3
    b = np.asarray(points_base_m, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape != b.shape or a.shape[0] < 3:
        raise InputError(f"registration needs N >= 3 matching 3-D points, got {a.shape} and {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise InputError("registration points must be finite")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    spread = np.linalg.svd(a - ca, compute_uv=False)
    if spread[1] <= 1e-9 * max(spread[0], 1e-12):
        raise InputError("registration points are collinear (or coincide): the rotation is undetermined")
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    R = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cb - R @ ca
    residuals = np.linalg.norm(a @ R.T + T[:3, 3] - b, axis=1)
    return RegistrationFit(T, float(np.sqrt(np.mean(residuals ** 2))))


def _as_transform(m) -> np.ndarray:
    T = np.asarray(m, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise InputError(f"registration must be a finite 4x4 homogeneous transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError("registration rotation block is not a proper rotation (orthonormal, det +1)")
    return T


def _check_mode(mode: str) -> str:
    if mode not in ("tx", "bx"):
        raise InputError(f"Aurora mode = {mode!r}: allowed tx, bx")
    return mode


def _flags(reading: ToolReading) -> str:
    if reading.status != ndi.OK:
        return reading.status
    return "out of volume" if reading.out_of_volume else ""


def _quaternion_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw])


def _matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> unit quaternion (w, x, y, z), w >= 0: the top eigenvector of Bar-Itzhack's
    symmetric K, stable at every angle (no branch on the largest diagonal term)."""
    K = np.array([[R[0, 0] - R[1, 1] - R[2, 2], R[1, 0] + R[0, 1], R[2, 0] + R[0, 2], R[2, 1] - R[1, 2]],
                  [R[1, 0] + R[0, 1], R[1, 1] - R[0, 0] - R[2, 2], R[2, 1] + R[1, 2], R[0, 2] - R[2, 0]],
                  [R[2, 0] + R[0, 2], R[2, 1] + R[1, 2], R[2, 2] - R[0, 0] - R[1, 1], R[1, 0] - R[0, 1]],
                  [R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1], R[0, 0] + R[1, 1] + R[2, 2]]]) / 3.0
    _, vectors = np.linalg.eigh(K)
    x, y, z, w = vectors[:, -1]
    q = np.array([w, x, y, z])
    return q * (1.0 if w >= 0 else -1.0)
