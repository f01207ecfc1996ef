"""The Teensy regulator firmware, in Python, behind a pseudo-terminal (docs/teensy-protocol.md).

It is the reference implementation of the device side: the client's tests run against it, and
`softcli emulate teensy` serves it backed by the simulated rig so the serial rig can be exercised
end to end without hardware. It follows the firmware pseudo-code of the protocol page closely
(integer centibar, one reply per line, the watchdog checked on every byte and every idle tick),
so a discrepancy found here is a discrepancy in the page.

Faults are injected on purpose (`inject`): corrupted replies, a stalled device, error replies.
It speaks firmware 1.1.0 (SETR, `sn=` in ID?) unless made with `firmware="1.0.0"`, and with
`monitor=False` its regulators read 0.00 bar whatever they are set to (unwired monitor outputs).
It keeps no per-command state: its memory stays flat however long it serves.
"""
from __future__ import annotations

import math
import re
import threading
import time

from ..errors import InputError, ProtocolError
from .ptyserver import PtyServer
from .teensy import (DEVICE_NAME, ERR_ARGUMENT, ERR_FAULT, ERR_FRAME, ERR_RANGE, ERR_TOO_LONG,
                     ERR_UNKNOWN, ERR_WATCHDOG, MAX_LINE, WATCHDOG_MAX_MS, WATCHDOG_MIN_MS, frame,
                     unframe)

FIRMWARE_VERSION = "1.1.0"  # 1.1.0: SETR and the sn= field of ID?; "1.0.0" emulates the old firmware
DEFAULT_WATCHDOG_MS = 500
FAULT_KINDS = ("corrupt", "stall", "error")

_CENTIBAR = re.compile(r"-?\d{1,3}(?:\.\d{1,2})?")  # what SET accepts: at most 0.01 bar resolution
_MS = re.compile(r"\d{1,5}")


class FirstOrderRegulators:
    """The default sink: each group's delivered pressure follows its setpoint with a lag.

    A 50 ms first-order lag and 0.01 bar quantisation of the reading are what the real
    regulators' monitor outputs look like to the Teensy, so the client sees the same shapes
    (measured lags commanded; readings on the 0.01 grid) without a simulated rig behind it.
    """

    def __init__(self, groups: int, tau_s: float = 0.05, clock=time.monotonic):
        self.tau_s = tau_s
        self._clock = clock
        self._target = [0.0] * groups
        self._p = [0.0] * groups
        self._t = clock()

    def _advance(self) -> None:
        now = self._clock()
        alpha = 1.0 - math.exp(-max(0.0, now - self._t) / self.tau_s)
        self._p = [p + alpha * (t - p) for p, t in zip(self._p, self._target)]
        self._t = now

    def set_pressures_bar(self, pressures) -> None:
        self._advance()
        self._target = [float(x) for x in pressures]

    def measured_pressures_bar(self) -> list:
        self._advance()
        return [round(p, 2) for p in self._p]

    def vent(self) -> None:
        self.set_pressures_bar([0.0] * len(self._target))


class _Refused(Exception):
    """A command the device answers with ERR <code> <text> (internal to the emulator)."""

    def __init__(self, code: int, text: str):
        super().__init__(text)
        self.code, self.text = code, text


class TeensyEmulator:
    """PtyServer handler speaking the Teensy protocol.

    `sink` (optional) receives what the regulators would do: `set_pressures_bar(list)`,
    `measured_pressures_bar() -> list`, `vent()`; the simulated rig provides one. Replies go to
    the function given to `attach` (PtyServer.write), or to `outbox` until one is attached.
    Thread-safe: the pty thread feeds and ticks while a test injects faults and reads state.
    """

    def __init__(self, sink=None, groups: int = 3, pmax_bar: float = 2.0, clock=time.monotonic,
                 firmware: str = FIRMWARE_VERSION, serial_number: int | None = None, monitor: bool = True):
        if not 1 <= int(groups) <= 16 or not 0 < pmax_bar < 100:
            raise InputError(f"groups = {groups}, pmax_bar = {pmax_bar}: allowed 1..16 groups, 0 < pmax < 100 bar")
        if firmware not in ("1.0.0", "1.1.0"):
            raise InputError(f"firmware = {firmware!r}: allowed 1.0.0, 1.1.0")
        self.firmware = firmware
        # the board's own id (a Teensy's is burnt into its OTP fuses): 32 bits, 8 hex digits in ID?
        self.serial_number = (id(self) * 2654435761) % 2**32 if serial_number is None else int(serial_number) % 2**32
        self.monitor = bool(monitor)  # False: the monitor outputs are unwired, every reading is 0.00
        self.groups = int(groups)
        self.pmax_cbar = round(pmax_bar * 100)
        self.sink = sink if sink is not None else FirstOrderRegulators(self.groups, clock=clock)
        self._clock = clock
        self._lock = threading.RLock()
        self.outbox: list[bytes] = []
        self._write = self.outbox.append
        self._line = bytearray()
        self._overflow = False
        self._faults = dict.fromkeys(FAULT_KINDS, 0)
        self._t0 = clock()
        self._last_command = self._t0
        self.watchdog_ms = DEFAULT_WATCHDOG_MS
        self.setpoint_bar = [0.0] * self.groups
        self.armed = False  # a SET was applied since the last vent: the watchdog is running
        self.latched = False  # vented by the watchdog: the next SET is refused with ERR 5
        # why it vented, oldest first; bounded (a soak vents on every condition): the newest 500 to
        # 1000, while `vent_count` and `watchdog_vents` count all of them
        self.vent_reasons: list[str] = []
        self._vents = 0
        self._watchdog_vents = 0
        self.commands = 0  # valid commands received (checksum right, command known)
        self._commands = {"ID?": self._cmd_id, "SET": self._cmd_set, "GET?": self._cmd_get,
                          "VENT": self._cmd_vent, "WDT": self._cmd_wdt, "PING": self._cmd_ping}
        if firmware != "1.0.0":
            self._commands["SETR"] = self._cmd_setr
        self._vent("power-up")

    # ---- PtyServer handler interface -------------------------------------------------------------
    def attach(self, write) -> None:
        """Send replies through `write(bytes)` (PtyServer.write) from now on."""
        self._write = write

    def feed(self, data: bytes) -> None:
        """Bytes from the host. The watchdog is checked first: a command ends a silence, it
        does not excuse it."""
        with self._lock:
            self._check_watchdog()
            for byte in data:
                self._take(byte)

    def tick(self) -> None:
        """Idle call (every ~50 ms from PtyServer): the watchdog must fire without traffic."""
        with self._lock:
            self._check_watchdog()

    # ---- faults and state ------------------------------------------------------------------------
    def inject(self, kind: str, n: int = 1) -> None:
        """Arm a fault for the next `n` lines: "corrupt" (reply with a wrong checksum, command
        executed), "stall" (line ignored, no reply; the watchdog keeps running, as on the real
        board's hardware timer), "error" (not executed, answered ERR 7)."""
        if kind not in FAULT_KINDS:
            raise InputError(f"fault kind = {kind!r}: allowed {', '.join(FAULT_KINDS)}")
        with self._lock:
            self._faults[kind] += int(n)

    def clear_faults(self) -> None:
        with self._lock:
            self._faults = dict.fromkeys(FAULT_KINDS, 0)

    @property
    def vent_count(self) -> int:
        return self._vents

    @property
    def watchdog_vents(self) -> int:
        return self._watchdog_vents

    @property
    def last_vent_reason(self) -> str:
        return self.vent_reasons[-1]

    def device_ms(self) -> int:
        """Milliseconds since power-up, wrapping like the firmware's 32-bit millis()."""
        return int((self._clock() - self._t0) * 1000) % 2**32

    # ---- line handling ---------------------------------------------------------------------------
    def _take(self, byte: int) -> None:
        """Assemble lines as the firmware does: a fixed buffer; an overlong line is dropped whole."""
        if byte != 0x0A:
            if len(self._line) < MAX_LINE + 1:  # +1: room for an optional CR
                self._line.append(byte)
            else:
                self._overflow = True
            return
        line, overflow = bytes(self._line), self._overflow
        self._line.clear()
        self._overflow = False
        if line in (b"", b"\r") and not overflow:
            return  # blank lines are ignored: the host may send LF to flush a half line
        if self._consume("stall"):
            return
        self._reply(self._too_long() if overflow else self._answer(line))

    def _answer(self, line: bytes) -> str:
        try:
            body = unframe(line)
        except ProtocolError:
            return f"ERR {ERR_FRAME} bad checksum"
        word, *args = body.split(" ")
        command = self._commands.get(word)
        if command is None:
            return f"ERR {ERR_UNKNOWN} unknown command"
        self._last_command = self._clock()  # a valid command feeds the watchdog, whatever its fate
        self.commands += 1
        if self._consume("error"):
            return f"ERR {ERR_FAULT} injected fault"
        try:
            return command(args)
        except _Refused as refused:
            return f"ERR {refused.code} {refused.text}"

    @staticmethod
    def _too_long() -> str:
        return f"ERR {ERR_TOO_LONG} line too long"

    def _reply(self, body: str) -> None:
        line = frame(body)
        if self._consume("corrupt"):
            line = line[:-3] + b"%02X\n" % (int(line[-3:-1], 16) ^ 0xFF)
        self._write(line)

    def _consume(self, kind: str) -> bool:
        if self._faults[kind] <= 0:
            return False
        self._faults[kind] -= 1
        return True

    # ---- safety ------------------------------------------------------------------------------------
    def _check_watchdog(self) -> None:
        silent_s = self._clock() - self._last_command
        if self.armed and silent_s * 1000 >= self.watchdog_ms:
            self._vent("watchdog")

    def _vent(self, reason: str) -> None:
        self.sink.vent()
        self.setpoint_bar = [0.0] * self.groups
        self.armed = False
        self.latched = reason == "watchdog"
        self.vent_reasons.append(reason)
        if len(self.vent_reasons) > 1000:
            del self.vent_reasons[:500]
        self._vents += 1
        self._watchdog_vents += reason == "watchdog"

    # ---- commands --------------------------------------------------------------------------------
    def _cmd_id(self, args) -> str:
        _no_args("ID?", args)
        body = f"ID {DEVICE_NAME} {self.firmware} groups={self.groups} pmax_bar={self.pmax_cbar / 100:.2f}"
        if self.firmware != "1.0.0":
            body += f" sn={self.serial_number:08X}"
        return body

    def _cmd_set(self, args) -> str:
        if self.latched:
            self.latched = False  # refused once: the host now knows the robot is at atmosphere
            raise _Refused(ERR_WATCHDOG, "watchdog vented")
        if len(args) != self.groups or not all(_CENTIBAR.fullmatch(a) for a in args):
            raise _Refused(ERR_ARGUMENT, f"bad argument: SET takes {self.groups} pressures")
        cbar = [round(float(a) * 100) for a in args]
        for i, c in enumerate(cbar):
            if not 0 <= c <= self.pmax_cbar:
                raise _Refused(ERR_RANGE, f"out of range p{i + 1}={c / 100:.2f} max={self.pmax_cbar / 100:.2f}")
        self.setpoint_bar = [c / 100 for c in cbar]
        self.sink.set_pressures_bar(list(self.setpoint_bar))
        self.armed = True
        return "OK"

    def _cmd_setr(self, args) -> str:
        """SET, then the GET? reply: one exchange per control tick (firmware 1.1.0)."""
        self._cmd_set(args)
        return self._cmd_get([])

    def _cmd_get(self, args) -> str:
        _no_args("GET?", args)
        readings = self.sink.measured_pressures_bar() if self.monitor else [0.0] * self.groups
        values = " ".join(f"{p:.2f}" for p in readings)
        return f"P {values} t={self.device_ms()}"

    def _cmd_vent(self, args) -> str:
        _no_args("VENT", args)
        self._vent("command")
        return "OK"

    def _cmd_wdt(self, args) -> str:
        if len(args) != 1 or not _MS.fullmatch(args[0]):
            raise _Refused(ERR_ARGUMENT, "bad argument: WDT takes one integer [ms]")
        ms = int(args[0])
        if not WATCHDOG_MIN_MS <= ms <= WATCHDOG_MAX_MS:
            raise _Refused(ERR_RANGE, f"out of range wdt={ms} min={WATCHDOG_MIN_MS} max={WATCHDOG_MAX_MS}")
        self.watchdog_ms = ms
        return "OK"

    def _cmd_ping(self, args) -> str:
        _no_args("PING", args)
        return "OK"


def _no_args(name: str, args) -> None:
    if args:
        raise _Refused(ERR_ARGUMENT, f"bad argument: {name} takes none")


def serve_teensy(sink=None, **kw) -> tuple[PtyServer, TeensyEmulator]:
    """Start an emulated Teensy on a fresh pty; the client opens `server.path`. Close the server
    to make the port vanish."""
    emulator = TeensyEmulator(sink, **kw)
    server = PtyServer(emulator, name="teensy")
    emulator.attach(server.write)
    return server.start(), emulator
