"""Host side of the Teensy pressure-regulator link (protocol: docs/teensy-protocol.md).

The Teensy drives three proportional regulators, one per chamber group. It is the only thing in
softcli that can pressurise the robot, so this client is strict: every reply is checksummed and
parsed completely, every doubt becomes an exception (`ProtocolError`, `DeviceTimeout`,
`DeviceLost`), limits are checked against what the device itself says it allows, and `vent()`
never raises, because it is called on every way out.

The framing helpers (`checksum`, `frame`, `unframe`) and the reply parser live here and are shared
with the emulator, so both ends of the link cannot disagree on the wire format.

The bytes go through a `rig.transport.Transport`: pyserial on the port by default, or the
`transport=` given (a `RecordedTransport` replays the exchanges of docs/teensy-protocol.md in tests).

Thread-safe: one lock covers each exchange (a command, its reply and any resend of it), so a
keep-alive thread may feed the watchdog while the main thread sets pressures; no other line can
fall between a command and its resend.
"""
from __future__ import annotations

import collections
import logging
import math
import re
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import serial

try:
    from termios import error as _TermiosError  # raised by flushes on a vanished POSIX tty
except ImportError:  # Windows
    class _TermiosError(Exception):
        pass

from ..errors import DeviceLost, DeviceTimeout, InputError, ProtocolError
from .transport import SerialTransport, Transport

log = logging.getLogger(__name__)

# Everything a failing or vanished port can raise (pyserial does not wrap termios errors).
PORT_ERRORS = (serial.SerialException, OSError, _TermiosError)

DEVICE_NAME = "softcli-teensy"
MAX_LINE = 64  # bytes before LF, both directions; the firmware's line buffer (see the protocol doc)
WATCHDOG_MIN_MS, WATCHDOG_MAX_MS = 50, 5000
RESOLUTION_BAR = 0.01  # the regulators' resolution: what SET carries

# Device error codes (docs/teensy-protocol.md, "Errors").
ERR_FRAME, ERR_RANGE, ERR_UNKNOWN, ERR_ARGUMENT, ERR_WATCHDOG, ERR_TOO_LONG, ERR_FAULT = 1, 2, 3, 4, 5, 6, 7


class WatchdogVented(ProtocolError):
    """The device vented on its watchdog and refused this SET (ERR 5).

    A distinct class because the caller's right reaction differs from a garbled line: the robot
    is now at atmosphere, so any controller state that assumed pressure is stale.
    """


class GarbledLine(ProtocolError):
    """A line damaged on the wire: a reply failing its checksum, or the device's ERR 1 about ours.

    Either way the command's effect is known (ERR 1: not executed) or harmless to repeat for a
    query, which is why queries may be resent after this and after nothing else.
    """


# ---- framing -------------------------------------------------------------------------------------
def checksum(body: bytes | str) -> int:
    """XOR of every byte of `body` (NMEA style): cheap on a Teensy, catches any single-byte error."""
    data = body.encode("ascii") if isinstance(body, str) else body
    value = 0
    for b in data:
        value ^= b
    return value


def frame(body: str) -> bytes:
    """One wire line: body, `*`, two upper-case hex digits of the checksum, LF."""
    return f"{body}*{checksum(body):02X}\n".encode("ascii")


_HEX = re.compile(rb"[0-9A-Fa-f]{2}")


def unframe(line: bytes) -> str:
    """The body of one received line, or ProtocolError if the line cannot be trusted.

    Accepts an optional CR before the LF (terminal programs send CRLF). The body must be printable
    ASCII without `*`, so a checksum that happens to match random bytes still cannot smuggle in
    control characters.
    """
    raw = bytes(line)
    if raw.endswith(b"\n"):
        raw = raw[:-1]
    if raw.endswith(b"\r"):
        raw = raw[:-1]
    if len(raw) > MAX_LINE:
        raise ProtocolError(f"line of {len(raw)} bytes exceeds {MAX_LINE}: {_show(line)}")
    body, star, tail = raw.rpartition(b"*")
    if not star or not _HEX.fullmatch(tail):
        raise GarbledLine(f"no *HH checksum: {_show(line)}")
    if any(b < 0x20 or b > 0x7E or b == 0x2A for b in body):
        raise GarbledLine(f"non-printable byte in line: {_show(line)}")
    if checksum(body) != int(tail, 16):
        raise GarbledLine(f"bad checksum (computed {checksum(body):02X}): {_show(line)}")
    return body.decode("ascii")


def _show(line: bytes) -> str:
    """A line as it can be printed in one error message, whatever bytes it holds."""
    return repr(bytes(line)[: MAX_LINE + 8])


# ---- replies -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DeviceInfo:
    """What `ID?` tells: the firmware and the device's own hard pressure limit."""

    firmware: str
    groups: int
    pmax_bar: float
    extra: dict = field(default_factory=dict)  # key=value fields a newer firmware may append


@dataclass(frozen=True)
class Reply:
    """One parsed reply. `kind` is "OK", "ID", "P" or "ERR"; the other fields belong to a kind."""

    kind: str
    body: str
    info: DeviceInfo | None = None
    pressures_bar: tuple = ()
    t_ms: int | None = None
    code: int | None = None
    text: str = ""


# Bounded digit counts: the parser must stay cheap and total on any input (int() refuses >4300 digits).
_NUMBER = re.compile(r"-?\d{1,3}\.\d{1,3}")
_INT = re.compile(r"\d{1,10}")
_KEY_VALUE = re.compile(r"([a-z_]{1,16})=(\S{1,16})")
_ERR = re.compile(r"ERR (\d{1,3})(?: (.*))?")


def parse_reply(line: bytes) -> Reply:
    """Parse one reply line completely; anything unexpected is a ProtocolError, nothing else."""
    body = unframe(line)
    word = body.split(" ", 1)[0]
    parser = _REPLY_PARSERS.get(word)
    if parser is None:
        raise ProtocolError(f"unexpected reply {body!r}")
    return parser(body)


def _parse_ok(body: str) -> Reply:
    if body != "OK":
        raise ProtocolError(f"malformed OK reply {body!r}")
    return Reply("OK", body)


def _parse_id(body: str) -> Reply:
    tokens = body.split(" ")
    if len(tokens) < 3 or tokens[1] != DEVICE_NAME or not tokens[2]:
        raise ProtocolError(f"not a {DEVICE_NAME} device: {body!r}")
    fields = {}
    for token in tokens[3:]:
        m = _KEY_VALUE.fullmatch(token)
        if m is None:
            raise ProtocolError(f"malformed field {token!r} in ID reply {body!r}")
        fields[m.group(1)] = m.group(2)
    groups, pmax = fields.pop("groups", ""), fields.pop("pmax_bar", "")
    if not (_INT.fullmatch(groups) and _NUMBER.fullmatch(pmax)):
        raise ProtocolError(f"ID reply lacks groups=<n> pmax_bar=<bar>: {body!r}")
    if not 1 <= int(groups) <= 16 or float(pmax) <= 0:
        raise ProtocolError(f"implausible device limits in {body!r}")
    return Reply("ID", body, info=DeviceInfo(tokens[2], int(groups), float(pmax), fields))


def _parse_pressures(body: str) -> Reply:
    tokens = body.split(" ")
    values, stamp = tokens[1:-1], tokens[-1]
    if not values or not stamp.startswith("t=") or not _INT.fullmatch(stamp[2:]):
        raise ProtocolError(f"malformed pressure reply {body!r}")
    if not all(_NUMBER.fullmatch(v) for v in values):
        raise ProtocolError(f"malformed pressure in {body!r}")
    return Reply("P", body, pressures_bar=tuple(float(v) for v in values), t_ms=int(stamp[2:]))


def _parse_err(body: str) -> Reply:
    m = _ERR.fullmatch(body)
    if m is None:
        raise ProtocolError(f"malformed error reply {body!r}")
    return Reply("ERR", body, code=int(m.group(1)), text=m.group(2) or "")


_REPLY_PARSERS = {"OK": _parse_ok, "ID": _parse_id, "P": _parse_pressures, "ERR": _parse_err}


def expect(reply: Reply, kind: str, command: str) -> Reply:
    """The reply if it is of the kind `command` calls for; a device ERR becomes a ProtocolError."""
    if reply.kind == "ERR":
        cls = _ERR_CLASSES.get(reply.code, ProtocolError)
        raise cls(f"teensy answered {command!r} with {reply.body!r}")
    if reply.kind != kind:
        raise ProtocolError(f"teensy answered {command!r} with {reply.body!r}, expected {kind}")
    return reply


_ERR_CLASSES = {ERR_WATCHDOG: WatchdogVented, ERR_FRAME: GarbledLine}


def format_set(pressures_bar, word: str = "SET") -> str:
    """The SET (or SETR) command for pressures already on the 0.01 bar grid."""
    return word + " " + " ".join(f"{p:.2f}" for p in pressures_bar)


def firmware_at_least(firmware: str, version: tuple) -> bool:
    """Whether a firmware string `X.Y.Z` (anything after a `-` or `+` ignored) is `version` or later."""
    head = re.split(r"[-+]", firmware, maxsplit=1)[0]
    try:
        parts = tuple(int(x) for x in head.split("."))
    except ValueError:
        return False
    return parts >= tuple(version)


SETR_SINCE = (1, 1, 0)  # firmware that knows SETR (set and read in one exchange)


class RetryBudget:
    """At most `per_s` retries in any sliding second; `count` is every retry ever taken."""

    def __init__(self, per_s: int):
        self.per_s = int(per_s)
        self.count = 0
        self._times: collections.deque = collections.deque()

    def take(self) -> bool:
        now = time.monotonic()
        while self._times and now - self._times[0] >= 1.0:
            self._times.popleft()
        if len(self._times) >= self.per_s:
            return False
        self._times.append(now)
        self.count += 1
        return True


# ---- the client ------------------------------------------------------------------------------------
class TeensyClient:
    """The regulator link: open, set and read group pressures, vent, close.

    `limits_bar` holds the per-group maximum the experiment may command (from the rig config);
    `limits_field` is that field's name as the user wrote it, so a refusal names it.
    """

    def __init__(self, port: str, limits_bar, baud: int = 115200, timeout_s: float = 0.2,
                 watchdog_ms: int = 500, limits_field: str = "limits_bar", max_retries_per_s: int = 3,
                 use_setr: bool | None = None, transport=None):
        self.port = port
        self.limits_field = limits_field
        self.limits_bar = _check_limits(limits_bar, limits_field)
        self.baud = int(baud)
        self.timeout_s = float(timeout_s)
        self.watchdog_ms = _check_watchdog(watchdog_ms)
        self.retry_budget = RetryBudget(_check_retries(max_retries_per_s))
        self.use_setr = use_setr  # None: from the firmware version ID? reports
        self.info: DeviceInfo | None = None
        self.last_sent_bar: np.ndarray | None = None
        self.last_clamped = False  # the last set_pressures had to clamp
        self.clamp_count = 0  # how many set_pressures calls clamped, for the run record
        self.last_device_ms: int | None = None
        self.last_exchange = 0.0  # time.monotonic() of the last complete exchange (fed the watchdog)
        # the longest interval between two exchanges while pressurised, and when it ended (the
        # host's side of a watchdog vent: the device saw at least this much silence)
        self.max_silence_s, self.max_silence_at = 0.0, 0.0
        self._armed_since_last = False
        self.pressurised = False  # a SET went out since the last confirmed VENT
        self.stats = collections.Counter()  # exchanges by command word, timeouts, garbled, err5
        self._lock = threading.RLock()
        self.transport = transport  # an open rig.transport.Transport (recorded exchanges); None: pyserial on `port`
        self._ser: Transport | None = None

    @property
    def retries(self) -> int:
        return self.retry_budget.count

    @property
    def where(self) -> str:
        return f"teensy on {self.port}"

    @property
    def n_groups(self) -> int:
        return len(self.limits_bar)

    @property
    def is_open(self) -> bool:
        return self._ser is not None

    # ---- lifecycle ----------------------------------------------------------------------------------
    def open(self) -> "TeensyClient":
        """Open the port, identify the device, refuse a config it cannot honour, arm the watchdog.

        Ends with VENT, so the session starts from a known state (atmosphere, no latched
        watchdog) whatever the previous session left behind.
        """
        if self._ser is not None:
            return self
        self._ser = self._open_port()
        try:
            with self._lock:
                self._ser.reset_input()
                self._ser.write(b"\n")  # ends any half line a previous session left in the device buffer
            self.info = self._query("ID?", "ID").info
            self._check_device(self.info)
            if self.use_setr is None:
                self.use_setr = firmware_at_least(self.info.firmware, SETR_SINCE)
            self._query(f"WDT {self.watchdog_ms}", "OK")
            self._query("VENT", "OK")
        except BaseException:
            self.close()
            raise
        log.info("teensy %s: firmware %s, %d groups, pmax %.2f bar, watchdog %d ms",
                 self.port, self.info.firmware, self.info.groups, self.info.pmax_bar, self.watchdog_ms)
        return self

    def close(self) -> None:
        """Vent, then release the port. Idempotent and silent on a dead device."""
        if self._ser is None:
            return
        if not getattr(self, "_vent_tried", False):  # vented (or tried: said once) since the last SET
            self.vent()
        with self._lock:
            ser, self._ser = self._ser, None
        try:
            ser.close()
        except PORT_ERRORS as exc:
            log.warning("teensy %s: closing the port failed: %s", self.port, exc)

    def __enter__(self) -> "TeensyClient":
        return self.open()

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    # ---- commands --------------------------------------------------------------------------------
    def set_pressures(self, pressures_bar) -> np.ndarray:
        """Command group pressures [bar]; returns what was sent (clamped, on the 0.01 bar grid).

        Clamping, not refusing: the controller may ask for a little more than the limit and the
        safe answer is the limit. `last_clamped`/`clamp_count` record that it happened.

        A lost or garbled reply is retried within the retry budget with the same setpoints: a
        SET is idempotent, and the resend goes out under the same lock as the first line, so no
        VENT of this host can fall between the two (the device handles lines in order).
        """
        sent = self._clamp(pressures_bar)
        self._vent_tried = False  # pressurised again: the next exit must vent
        self.pressurised = True
        self._query(format_set(sent), "OK")
        self.last_sent_bar = sent
        return sent

    def set_and_read(self, pressures_bar) -> tuple[np.ndarray, np.ndarray]:
        """Command group pressures and read the delivered ones in the same tick: (sent, measured).

        One `SETR` exchange on firmware that has it (ID? reports 1.1.0 or later), else `SET`
        then `GET?` (protocol 1.0). Both are retried within the budget like any other command.
        """
        sent = self._clamp(pressures_bar)
        self._vent_tried = False
        self.pressurised = True
        with self._lock:
            if self.use_setr:
                reply = self._query(format_set(sent, "SETR"), "P")
                self.last_sent_bar = sent
                return sent, self._pressures_of(reply)
            self._query(format_set(sent), "OK")
            self.last_sent_bar = sent
            return sent, self.measured()

    def measured(self) -> np.ndarray:
        """Delivered pressures [bar] as the device measures them (GET?)."""
        return self._pressures_of(self._query("GET?", "P"))

    def _pressures_of(self, reply: Reply) -> np.ndarray:
        if len(reply.pressures_bar) != self.n_groups:
            raise ProtocolError(f"{self.where}: sent {len(reply.pressures_bar)} pressures, expected "
                                f"{self.n_groups}: {reply.body!r}")
        self.last_device_ms = reply.t_ms
        return np.array(reply.pressures_bar, dtype=float)

    def ping(self) -> None:
        """Feed the watchdog without changing anything (for long waits without SET or GET?)."""
        self._query("PING", "OK")

    def vent(self) -> bool:
        """Vent every chamber now. Never raises: True if the device confirmed, False otherwise.

        Called on every exit path, including after the device vanished; a failure is logged, and
        the device's own watchdog vents it anyway within `watchdog_ms`.
        """
        if self._ser is None:
            log.debug("teensy %s: vent with the port closed; nothing to do", self.port)
            return False
        self._vent_tried = True
        try:
            self._query("VENT", "OK")
            self.pressurised = False
            return True
        except Exception as exc:  # noqa: BLE001 - whatever went wrong, the exit path must go on
            log.warning("teensy %s: VENT not confirmed (%s); the device watchdog vents within %d ms",
                        self.port, exc, self.watchdog_ms)
            return False

    # ---- internals -----------------------------------------------------------------------------
    def _open_port(self) -> Transport:
        if self.transport is not None:
            return self.transport
        # exclusive: two processes driving one regulator would fight and feed each other's watchdog
        try:
            return SerialTransport.open(self.port, self.baud, timeout=self.timeout_s,
                                        write_timeout=self.timeout_s, exclusive=True)
        except PORT_ERRORS as exc:
            raise DeviceLost(f"{self.where}: cannot open the port ({exc})") from exc

    def _check_device(self, info: DeviceInfo) -> None:
        """Refuse limits the device itself does not allow: its pmax is the firmware's hard stop."""
        if info.groups != self.n_groups:
            raise InputError(f"{self.limits_field} = {self.limits_bar.tolist()} has {self.n_groups} "
                             f"groups but the {self.where} reports groups={info.groups}")
        for i, limit in enumerate(self.limits_bar.tolist()):
            if limit > info.pmax_bar + 1e-9:
                raise InputError(f"{self.limits_field}[{i}] = {limit:g} bar (group {i + 1}) exceeds the device's "
                                 f"pressure_max_bar = {info.pmax_bar:.2f} (teensy on {self.port})")

    def _clamp(self, pressures_bar) -> np.ndarray:
        p = np.asarray(pressures_bar, dtype=float).reshape(-1)
        if p.shape[0] != self.n_groups or not np.all(np.isfinite(p)):
            raise InputError(f"pressures_bar = {p.tolist()}: need {self.n_groups} finite values")
        # The grid top is floored so that rounding can never carry a value above its limit.
        top = np.floor(self.limits_bar / RESOLUTION_BAR + 1e-6) * RESOLUTION_BAR
        sent = np.clip(np.round(p / RESOLUTION_BAR) * RESOLUTION_BAR, 0.0, top)
        self.last_clamped = bool(np.any((p < 0.0) | (p > self.limits_bar + 1e-9)))
        if self.last_clamped:
            self.clamp_count += 1
            log.debug("teensy %s: clamped %s to %s", self.port, p.tolist(), sent.tolist())
        return sent

    def _query(self, command: str, kind: str) -> Reply:
        """One exchange, resent after a garbled reply (or ERR 1) or no reply within the timeout,
        while the retry budget (max_retries_per_s in any second) lasts; beyond it the error goes up.

        Every command of the protocol is safe to repeat: queries change nothing, SET/SETR carry
        the same setpoints, VENT and WDT end in the same state. An ERR 5 (watchdog vented) or any
        other refusal is never resent: it is an answer, not a glitch.
        """
        with self._lock:
            self.stats[command.split(" ", 1)[0]] += 1
            while True:
                try:
                    reply = self._command(command, kind)
                    self._exchanged()
                    return reply
                except (GarbledLine, DeviceTimeout) as exc:
                    self.stats["timeouts" if isinstance(exc, DeviceTimeout) else "garbled"] += 1
                    if self._ser is None or not self.retry_budget.take():
                        if self.retry_budget.count:
                            raise type(exc)(f"{exc} (retry budget of {self.retry_budget.per_s}/s spent; "
                                            f"{self.retry_budget.count} retries in this session)") from None
                        raise
                    log.warning("%s: %s failed (%s); retry %d", self.where, command.split(" ", 1)[0], exc,
                                self.retry_budget.count)
                except WatchdogVented:
                    self.stats["err5"] += 1
                    self._exchanged()
                    raise

    def _exchanged(self) -> None:
        """An exchange completed: the silence since the previous one counts if the device's
        watchdog was running through it (pressurised then and now)."""
        now = time.monotonic()
        if self._armed_since_last and self.pressurised and now - self.last_exchange > self.max_silence_s:
            self.max_silence_s, self.max_silence_at = now - self.last_exchange, now
        self.last_exchange, self._armed_since_last = now, self.pressurised

    def _command(self, command: str, kind: str) -> Reply:
        """Send one line, read exactly one reply line, check it is the reply `command` calls for."""
        if self._ser is None:
            raise DeviceLost(f"{self.where}: port not open")
        line = self._transact(frame(command))
        try:
            reply = parse_reply(line)
        except ProtocolError as exc:  # same class, with the port and command added
            raise type(exc)(f"{self.where}, reply to {command!r}: {exc}") from None
        try:
            return expect(reply, kind, command)
        except ProtocolError as exc:
            raise type(exc)(f"{self.where}: {exc}") from None

    def _transact(self, data: bytes) -> bytes:
        """Write a line and read the one reply; map pyserial's failures onto softcli's errors.

        Stale input is dropped first: after a timeout, a late reply must not be taken for the
        answer to the next command.
        """
        try:
            self._ser.reset_input()
            self._ser.write(data)
            line = self._ser.read_until(b"\n", MAX_LINE + 2)
        except serial.SerialTimeoutException as exc:
            raise DeviceTimeout(f"{self.where}: write blocked for {self.timeout_s:g} s") from exc
        except PORT_ERRORS as exc:
            raise DeviceLost(f"{self.where}: port failed ({exc})") from exc
        except (TypeError, AttributeError) as exc:  # the port was closed under us by another thread
            raise DeviceLost(f"{self.where}: port closed ({exc})") from exc
        if not line.endswith(b"\n"):
            if len(line) > MAX_LINE:
                raise ProtocolError(f"{self.where}: reply longer than {MAX_LINE} bytes: {_show(line)}")
            raise DeviceTimeout(f"{self.where}: no reply to {data.decode().strip()!r} within "
                                f"{self.timeout_s:g} s" + (f" (partial {_show(line)})" if line else ""))
        return line


def _check_limits(limits_bar, name: str) -> np.ndarray:
    try:
        limits = np.asarray(limits_bar, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {limits_bar!r}: need one maximum pressure [bar] per group") from None
    if limits.size == 0 or not all(math.isfinite(x) and x >= 0 for x in limits.tolist()):
        raise InputError(f"{name} = {limits.tolist()}: need one finite maximum >= 0 bar per group")
    return limits


def _check_retries(value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 100:
        raise InputError(f"max_retries_per_s = {value!r}: allowed 0 to 100 (integer)")
    return value


def _check_watchdog(watchdog_ms) -> int:
    try:
        value = int(watchdog_ms)
    except (TypeError, ValueError):
        value = None
    if value is None or value != watchdog_ms or not WATCHDOG_MIN_MS <= value <= WATCHDOG_MAX_MS:
        raise InputError(f"watchdog_ms = {watchdog_ms}: allowed {WATCHDOG_MIN_MS} to {WATCHDOG_MAX_MS} (integer)")
    return value
