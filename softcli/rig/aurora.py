"""Client for the NDI Aurora electromagnetic tracker over a serial port, and the tracker-to-base
registration.

The tracker is polled (TX or BX request, one reply): `next_frame()` polls until the tracker's frame
number changes, so a caller looping at the tracker's 40 Hz gets every frame exactly once and never
the same frame twice. Faults surface as the typed errors of softcli.errors so that a SerialRig can
vent and stop: a reply that fails its CRC or says ERRORxx -> ProtocolError; no reply in time ->
DeviceTimeout; the port failing or vanishing -> DeviceLost; the tool missing for too many frames
-> ToolMissing. A single missing or out-of-volume frame is a flagged reading, not an error. Every
message starts "aurora on <port>:".

Transient faults of a tracking poll (a reply failing its CRC, no reply, a frame number that does
not move) are retried, since a TX/BX poll is safe to repeat: within a budget of `retries_per_s`
(a token bucket holding max(1, retries_per_s); 0 turns retries off) and at most MAX_RETRIES_PER_POLL times in a row.
Each is counted in `retries` and noted in `retry_log`; beyond the budget the error is raised.

The bytes go through a `rig.transport.Transport`: pyserial on the port by default, or the
`transport=` given (a `RecordedTransport` replays recorded exchanges in tests).

open() finds the tracker at whatever rate it was left at (a host killed while tracking leaves it
at the session's rate): INIT at 9600, then at the configured baud, then after a serial break
(which resets it to 9600 and makes it answer RESET), and the unit's serial number is read (VER).

Positions leave this module in metres, in the robot base frame (`to_base`, `sample`); the
tracker's millimetres stay in ToolReading.position_mm.
"""
from __future__ import annotations

import contextlib
import math
import time
from collections import deque
from typing import NamedTuple

import numpy as np
import serial

from ..errors import DeviceLost, DeviceTimeout, InputError, ProtocolError, ToolMissing
from . import ndi
from .base import Sample
from .ndi import ToolReading, TrackingFrame
from .transport import SerialTransport, Transport

try:  # pyserial lets termios.error (not an OSError) through from tcflush on a vanished pty
    from termios import error as _TermiosError
except ImportError:  # not POSIX
    _TermiosError = OSError

INIT_SETTLE_S = 0.1  # ndicapi pauses 100 ms after INIT and after COMM before the next command
BREAK_S = 0.25  # a serial break resets the tracker to 9600 baud; it answers RESET
MIN_FRAME_WAIT_S = 0.1  # next_frame waits at least this (4 Aurora frames) for a new frame number
PROBE_TIMEOUT_S = 0.3  # INIT probe at a guessed baud (ndicapi's probe waits 100 ms + 100 ms)
RESET_TIMEOUT_S = 7.0  # wait for RESET after a break (ndicapi's ndiSerialProbe allows 7 s)
MAX_RETRIES_PER_POLL = 2  # one poll is tried at most 1 + this many times, whatever the budget
RETRY_LOG_LEN = 64  # retry_log keeps the latest this many (monotonic_t, what)
_FRAME_MODULUS = 1 << 32


class AuroraClient:
    """One Aurora on one serial port. Use as a context manager, or open() ... close().

    mode "tx" polls text replies (0.01 mm, 1e-4 resolution); "bx" binary float32 replies (shorter
    and exact). reply_option 0x0801 also reports poses that are out of volume (still flagged).
    registration: 4x4 homogeneous transform, tracker frame -> robot base frame, translation in m.
    retries_per_s: budget of poll retries (CRC error, no reply, stuck frame number); 0: none.
    reset_timeout_s: how long open() waits for RESET after a serial break.
    """

    def __init__(self, port: str, baud: int = 115200, timeout_s: float = 0.5, mode: str = "tx",
                 registration=None, max_missing_frames: int = 20, poll_interval_s: float = 0.002,
                 reply_option: int = ndi.REPLY_TRANSFORMS, retries_per_s: float = 3.0,
                 reset_timeout_s: float = RESET_TIMEOUT_S, transport=None):
        _check_mode(mode)
        ndi.comm_command(baud)  # validates baud
        if reply_option not in (ndi.REPLY_TRANSFORMS, ndi.REPLY_TRANSFORMS | ndi.REPLY_ALL_TRANSFORMS):
            raise InputError(f"Aurora reply_option = {reply_option:#06x}: allowed 0x0001, 0x0801")
        if not timeout_s > 0 or max_missing_frames < 0:
            raise InputError("Aurora timeout_s must be > 0 and max_missing_frames >= 0")
        if not (math.isfinite(retries_per_s) and retries_per_s >= 0):
            raise InputError(f"Aurora retries_per_s = {retries_per_s!r}: allowed a finite number >= 0")
        if not reset_timeout_s > 0:
            raise InputError(f"Aurora reset_timeout_s = {reset_timeout_s!r}: allowed > 0")
        self.port, self.baud, self.timeout_s, self.mode = port, baud, float(timeout_s), mode
        self.retries_per_s, self.reset_timeout_s = float(retries_per_s), float(reset_timeout_s)
        self.retries = 0  # transient faults retried (CRC, no reply, frame stuck), over this client's life
        self.retry_log: deque[tuple[float, str]] = deque(maxlen=RETRY_LOG_LEN)  # (monotonic_t, what)
        self._tokens, self._tokens_t = self._retry_capacity(), time.monotonic()
        self.serial_number: str | None = None  # VER's "NDI S/N:", read at open()
        self.found_at: str | None = None  # how open() found it: "9600 baud", "115200 baud" or "break"
        self.max_missing_frames = int(max_missing_frames)
        self.poll_interval_s = float(poll_interval_s)
        self.reply_option = reply_option
        self.registration = _as_transform(np.eye(4) if registration is None else registration)
        self._q_registration = _matrix_to_quaternion(self.registration[:3, :3])
        self.handles: list[int] = []  # enabled port handles, from PHSR:04 at open()
        self.warnings: list[str] = []  # WARNINGxx replies during bring-up, kept for the run log
        self.frames_dropped = 0  # frames the tracker made that next_frame() never saw
        self.tracking = False
        self.transport = transport  # an open rig.transport.Transport (recorded exchanges); None: pyserial on `port`
        self._serial: Transport | None = None
        self._last_frame: int | None = None
        self._missing_run: dict[int, int] = {}

    # ---- lifecycle ----------------------------------------------------------------------------
    def open(self) -> "AuroraClient":
        """Find the tracker (INIT at 9600, at `baud`, after a break), COMM to `baud`, read its serial
        number (VER), PINIT/PENA every tool, TSTART."""
        self._last_frame, self.frames_dropped, self.warnings = None, 0, []
        self.serial_number = self.found_at = None
        try:
            with self._io("open"):
                self._serial = self.transport if self.transport is not None else SerialTransport.open(
                    self.port, 9600, bytesize=8, parity="N", stopbits=1, timeout=self.timeout_s,
                    write_timeout=self.timeout_s, exclusive=True)
            self._initialise()
            self._expect_okay(ndi.comm_command(self.baud))
            time.sleep(INIT_SETTLE_S)
            self._set_baud(self.baud)
            self.serial_number = self._read_serial_number()
            self._enable_tools()
            self._expect_okay("TSTART:")
            self.tracking = True
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        """TSTOP, COMM back to 9600 (so the next open finds it at once), close. Never raises."""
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
    def command(self, cmd: str, timeout_s: float | None = None) -> str:
        """Send one text command (CRC added) and return the checked reply text without its CRC."""
        self._send(cmd)
        return self._checked(ndi.check_reply, self._read_text(timeout_s))

    def _expect_okay(self, cmd: str, timeout_s: float | None = None) -> None:
        reply = self.command(cmd, timeout_s)
        if reply.startswith("WARNING"):
            self.warnings.append(f"{cmd} -> {reply}")
        elif reply != "OKAY":
            raise ProtocolError(f"{self._who}: {cmd}: expected OKAY, got {reply[:40]!r}")

    def _initialise(self) -> None:
        """INIT wherever the tracker is: at 9600 (power-on, or a clean close: ndicapi's first try
        too), at `baud` (a session that died left it there), then after a serial break (resets it
        to 9600, answers RESET). 9600 first costs a crash recovery one probe; `baud` first would
        cost every clean start one."""
        tried = []
        for baud in dict.fromkeys((9600, self.baud)):
            self._set_baud(baud)
            if self._init_at(f"{baud} baud", min(self.timeout_s, PROBE_TIMEOUT_S)):
                return
            tried.append(f"INIT at {baud} baud")
        reset = self._reset_by_break()
        if self._init_at("break", self.timeout_s):
            return
        tried.append(f"a serial break ({'answered RESET' if reset else 'no RESET'}) and INIT at 9600")
        raise DeviceTimeout(f"{self._who}: no tracker answered: tried {', '.join(tried)} "
                            f"(is it powered and connected, and is {self.port} its port?)")

    def _init_at(self, where: str, timeout_s: float) -> bool:
        """INIT at the port's current rate. A tracker that answers with an error (it was left with
        part of a command in its buffer, which our INIT completed) is asked once more."""
        for attempt in range(2):
            try:
                self._expect_okay("INIT:", timeout_s)
            except DeviceTimeout:
                return False  # nobody at this rate (or noise without a CR)
            except ProtocolError:
                if attempt:
                    raise
                time.sleep(INIT_SETTLE_S)
                continue
            self.found_at = where
            time.sleep(INIT_SETTLE_S)
            return True
        return False

    def _reset_by_break(self) -> bool:
        """Serial break at 9600: the tracker resets and answers RESET (within reset_timeout_s, as
        ndicapi allows). Whether RESET came back; a pty passes no break, and INIT decides anyway."""
        self._set_baud(9600)
        with self._io("serial break"):
            self._serial.reset_input()
            self._serial.send_break(BREAK_S)
        try:
            reply = self._checked(ndi.check_reply, self._read_text(self.reset_timeout_s))
        except (DeviceTimeout, ProtocolError):
            return False
        time.sleep(INIT_SETTLE_S)
        return reply == "RESET"

    def _set_baud(self, baud: int) -> None:
        with self._io(f"set the port to {baud} baud"):
            if self._serial.baudrate != baud:
                self._serial.baudrate = baud

    def _read_serial_number(self) -> str | None:
        """The unit's serial number: the "NDI S/N:" line of VER:4 (VER:0 where 4 is refused);
        None if neither carries one."""
        for option in (4, 0):
            try:
                return ndi.parse_serial_number(self.command(f"VER:{option}"))
            except ndi.NDIError:
                continue
        return None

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
            raise ToolMissing(f"{self._who}: no tool enabled (is a sensor plugged in?)")
        self._missing_run = {h: 0 for h in self.handles}

    # ---- tracking -----------------------------------------------------------------------------
    def poll(self, mode: str | None = None) -> TrackingFrame:
        """One TX or BX request: the tracker's latest frame, whether or not it is new. A reply that
        fails its CRC, or none in time, is asked for again within the retry budget."""
        mode = _check_mode(mode or self.mode)
        cmd = f"{mode.upper()}:{self.reply_option:04X}"
        for attempt in range(MAX_RETRIES_PER_POLL + 1):
            try:
                return self._poll_once(mode, cmd)
            except (ndi.NDIError, DeviceLost):
                raise  # the tracker said no, or the port is gone: repeating cannot help
            except (ProtocolError, DeviceTimeout) as e:
                if not self._transient(e) or not self._may_retry(e, attempt):
                    raise
        raise AssertionError("unreachable")

    def _poll_once(self, mode: str, cmd: str) -> TrackingFrame:
        self._send(cmd)
        if mode == "bx":
            return self._checked(ndi.parse_bx, self._read_binary())
        return self._checked(ndi.parse_tx, self._checked(ndi.check_reply, self._read_text()))

    @staticmethod
    def _transient(e: Exception) -> bool:
        """A CRC error or a missing/incomplete reply: noise on the line, safe to ask again. A reply
        with a good CRC that does not parse is the device's fault and is not retried."""
        return isinstance(e, DeviceTimeout) or "CRC" in str(e)

    def _retry_capacity(self) -> float:
        """Retries that may come at once: max(1, retries_per_s); none when retries_per_s is 0."""
        return max(1.0, self.retries_per_s) if self.retries_per_s > 0 else 0.0

    def _may_retry(self, e: Exception, attempt: int) -> bool:
        """Spend one retry on `e`: False (raise it) after MAX_RETRIES_PER_POLL in a row or once the
        budget of retries_per_s is spent, its message then saying which. Logged either way."""
        now, what = time.monotonic(), str(e)
        self._tokens = min(self._retry_capacity(), self._tokens + (now - self._tokens_t) * self.retries_per_s)
        self._tokens_t = now
        if attempt >= MAX_RETRIES_PER_POLL or self._tokens < 1.0:
            why = (f"asked {attempt + 1} times in a row" if attempt >= MAX_RETRIES_PER_POLL else
                   f"retry budget of {self.retries_per_s:g}/s spent")
            self.retry_log.append((now, f"not retried ({why}): {what}"))
            e.args = (f"{what} ({why})",)
            return False
        self._tokens -= 1.0
        self.retries += 1
        self.retry_log.append((now, what))
        return True

    def read(self) -> list[ToolReading]:
        """The readings of the latest frame (no waiting, no missing-frame accounting)."""
        return list(self.poll().tools)

    def next_frame(self) -> TrackingFrame:
        """Poll until the frame number changes; return that frame. A frame number stuck for
        max(timeout_s, 0.1 s) is waited for again within the retry budget, then DeviceTimeout.
        ToolMissing once a tool has not been usable for more than max_missing_frames consecutive
        frames."""
        wait_s = max(self.timeout_s, MIN_FRAME_WAIT_S)
        deadline, stuck = time.monotonic() + wait_s, 0
        while True:
            frame = self.poll()
            if self._is_new(frame.frame):
                break
            if time.monotonic() > deadline:
                e = DeviceTimeout(f"{self._who}: frame number stuck at {frame.frame} for {wait_s:g} s")
                if not self._may_retry(e, stuck):
                    raise e
                stuck += 1
                deadline = time.monotonic() + wait_s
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
                raise ToolMissing(f"{self._who}: tool {h:02X}: {why} for {run} consecutive frames "
                                  f"(max_missing_frames = {self.max_missing_frames})")

    # ---- frames -------------------------------------------------------------------------------
    def to_base(self, reading: ToolReading) -> tuple[np.ndarray, np.ndarray]:
        """(position [m], quaternion w,x,y,z) of a reading in the robot base frame."""
        if reading.position_mm is None or reading.quaternion is None:
            raise ToolMissing(f"{self._who}: tool {reading.handle:02X} is {reading.status}: no pose to convert")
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
    @property
    def _who(self) -> str:
        return f"aurora on {self.port}"

    def _checked(self, parse, data):
        """parse(data), its ProtocolError (or NDIError) carrying the device and the port."""
        try:
            return parse(data)
        except ProtocolError as e:
            if not str(e).startswith(self._who):
                e.args = (f"{self._who}: {e}",)
            raise

    @contextlib.contextmanager
    def _io(self, what: str):
        """Map pyserial's and the OS's failures to the rig's typed errors."""
        try:
            yield
        except serial.SerialTimeoutException as e:
            raise DeviceTimeout(f"{self._who}: {what}: write timed out") from e
        except (serial.SerialException, OSError, _TermiosError) as e:
            raise DeviceLost(f"{self._who}: {what}: {e}") from e

    def _send(self, cmd: str) -> None:
        """Drop stale input (a late or partial reply of a failed command), then send."""
        if self._serial is None:
            raise DeviceLost(f"{self._who}: port is not open")
        with self._io(f"send {cmd}"):
            self._serial.reset_input()
            self._serial.write(ndi.frame_command(cmd))

    def _read_text(self, timeout_s: float | None = None) -> bytes:
        """Bytes up to and including CR, within timeout_s (default self.timeout_s; chunked:
        pyserial's read_until reads 1 byte per call)."""
        timeout_s = self.timeout_s if timeout_s is None else float(timeout_s)
        patient = timeout_s > self.timeout_s  # an empty read is not yet the end (RESET after a break)
        deadline = time.monotonic() + timeout_s
        buf = bytearray()
        with self._io("read"), self._read_timeout(min(timeout_s, self.timeout_s)):
            while not buf.endswith(b"\r"):
                chunk = self._serial.read(max(1, self._serial.in_waiting))
                buf += chunk
                if (not chunk and not patient) or time.monotonic() > deadline:
                    raise DeviceTimeout(f"{self._who}: no complete reply within {timeout_s:g} s "
                                        f"(got {bytes(buf[:24])!r})")
        return bytes(buf)

    @contextlib.contextmanager
    def _read_timeout(self, seconds: float):
        """The port's read timeout set to `seconds` for a probe, then back (untouched when equal:
        pyserial reconfigures the port on every change)."""
        before = self._serial.timeout
        if before == seconds:
            yield
            return
        self._serial.timeout = seconds
        try:
            yield
        finally:
            with contextlib.suppress(Exception):
                self._serial.timeout = before

    def _read_exact(self, n: int) -> bytes:
        with self._io("read"):
            data = self._serial.read(n)
        if len(data) < n:
            raise DeviceTimeout(f"{self._who}: BX reply incomplete after {self.timeout_s:g} s "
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
