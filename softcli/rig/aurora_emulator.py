"""A software Aurora behind a pseudo-terminal: the device side of AuroraClient's serial port.

It speaks the subset of the NDI Combined API that the client uses (INIT, COMM, PHSR, PHF, PINIT,
PENA, TSTART, TSTOP, TX, BX, BEEP, VER, and RESET as a stand-in for a serial break), checks command
CRCs, answers ERRORxx where a tracker would, and injects faults on demand, so the client's bring-up,
rates and failure paths can be tested without the hardware; clients nobody here wrote (ndicapi,
scikit-surgerynditracker) drive it too.

Baud rate, as on the tracker: it powers up at 9600 baud; after COMM it answers OKAY at the old rate
and from then on hears only a client whose line is set to the new rate (the pty's shared termios
tells the rate the client set), until a break. Bytes sent at another rate are noise to it: they are
dropped unanswered and counted in `garbled_bytes`; a reply sent while the client's line is at
another rate reaches it as NUL bytes (framing errors, as a POSIX port without IGNPAR delivers them).
So a tracker left at 115200 by a host that died stays at 115200 for the next session, as a real one
does, until that session finds it there or sends a break.

The serial break: a pty carries none (Linux's pty driver has no break_ctl, so tcsendbreak on the
client's end is a silent no-op the emulator cannot see). `serial_break()` is what the tracker does
when it sees one (power-on state, 9600 baud, then `RESET` + CRC sent at 9600); whoever can observe
the client's break calls it (tests patch pyserial's send_break to do so). The `RESET:` command does
the same for clients in other processes; it is not part of NDI's API.

VER answers every reply option with the layout of a VER:0/VER:4 reply, including the
`NDI S/N: <serial_number>` line third-party NDI wrappers read the serial number from.

Memory stays flat however long it serves: `commands` keeps only the last COMMAND_LOG commands
(`commands_received` counts all), a line without CR is dropped beyond MAX_LINE bytes, and nothing
else grows per command or frame. Replies are built
with the same ndi.format_* functions the parsers invert; the tests also check them against
hand-written layouts, so a shared mistake does not go unseen.

The frame counter runs at rate_hz of `clock` from construction, and the pose of frame f is
pose_source((f - 1) / rate_hz): asking twice within a frame returns the same frame, as on the
tracker.
"""
from __future__ import annotations

import math
import threading
import time
from collections import deque

import numpy as np

from ..errors import InputError
from . import ndi
from .ndi import NDIError, TrackingFrame
from .ptyserver import PtyServer

_TRACKING_PORT = ndi.PORT_OCCUPIED | ndi.PORT_INITIALIZED | ndi.PORT_ENABLED
_WITHOUT_INIT = {"INIT", "COMM", "VER", "BEEP", "RESET"}
_PHSR_FILTERS = {  # PHSR reply option -> which handles (by port status)
    0x00: lambda s: True,
    0x01: lambda s: False,  # handles to be freed: the emulator never leaves any
    0x02: lambda s: not s & ndi.PORT_INITIALIZED,
    0x03: lambda s: s & ndi.PORT_INITIALIZED and not s & ndi.PORT_ENABLED,
    0x04: lambda s: bool(s & ndi.PORT_ENABLED),
}
FREEZE_TAG = " AURORA Rev 008"  # a firmware whose Combined API has TX and BX (as read after "Freeze Tag:")
FAULT_KINDS = ("missing", "out_of_volume", "corrupt_crc", "stall", "error", "vanish")
SERIAL_NUMBER = "EMU00001"  # VER's "NDI S/N:" field (8 characters, as on NDI's units)
COMMAND_LOG = 256  # commands kept in AuroraEmulator.commands (the tests read the recent ones)
MAX_LINE = 4096  # bytes without a CR kept before they are dropped as noise (a command is < 100)


class AuroraEmulator:
    """PtyServer handler: feed(bytes) in, replies out through the `write` given to bind()."""

    def __init__(self, pose_source, rate_hz: float = 40.0, handles=(0x0A,), clock=time.monotonic,
                 rms_mm: float = 0.05, freeze_tag: str = FREEZE_TAG, serial_number: str = SERIAL_NUMBER):
        if not rate_hz > 0 or not handles:
            raise InputError("AuroraEmulator needs rate_hz > 0 and at least one handle")
        self.pose_source, self.rate_hz, self.clock, self.rms_mm = pose_source, float(rate_hz), clock, rms_mm
        self.handles = tuple(int(h) for h in handles)
        self.freeze_tag = str(freeze_tag)
        self.serial_number = str(serial_number)
        if not self.serial_number or not self.serial_number.isprintable() or " " in self.serial_number:
            raise InputError(f"AuroraEmulator serial_number = {serial_number!r}: allowed a non-empty "
                             f"printable string without spaces")
        self.garbled_bytes = 0  # bytes heard while the client's line rate differed from ours
        self.commands: deque[str] = deque(maxlen=COMMAND_LOG)  # the latest commands (CRC stripped)
        self.commands_received = 0  # all of them
        self.breaks = 0  # serial breaks seen (serial_break calls)
        self.last_exception: BaseException | None = None  # from pose_source, answered as ERROR1A
        self._write, self._vanish, self._line_baud = None, None, None
        self._lock = threading.Lock()
        self._buffer = bytearray()
        self._t0 = clock()
        self._pose_cache: tuple[int, object] = (-1, None)
        self._windows: dict[str, tuple[int, float, tuple]] = {}  # missing / out_of_volume frames
        self._corrupt_replies = 0  # next replies to send with a wrong CRC
        self._error_codes: list[int] = []  # next replies to replace by ERRORxx
        self._stall_until = -math.inf
        self._power_on()

    def bind(self, write, vanish=None, line_baud=None) -> "AuroraEmulator":
        """Where replies go (PtyServer.write), how to make the port vanish (PtyServer.close) and
        how to read the rate the client's line is set to (PtyServer.line_baud; None: not checked)."""
        self._write, self._vanish, self._line_baud = write, vanish, line_baud
        return self

    def _power_on(self) -> None:
        self.baud, self.initialised, self.tracking = 9600, False, False
        self._reinitialise()

    def _reinitialise(self) -> None:
        self.tracking = False
        self.port_status = {h: ndi.PORT_OCCUPIED for h in self.handles}

    # ---- frames -------------------------------------------------------------------------------
    def current_frame(self) -> int:
        return int((self.clock() - self._t0) * self.rate_hz) + 1

    def frame_time(self, frame: int) -> float:
        """Seconds since start at which frame `frame` was measured (what pose_source was given)."""
        return (frame - 1) / self.rate_hz

    def _pose(self, frame: int):
        """pose_source at the frame's time, once per frame (so TX and BX of a frame agree)."""
        if self._pose_cache[0] != frame:
            pose = self.pose_source(self.frame_time(frame))
            if pose is not None:
                q = np.asarray(pose[1], dtype=float).reshape(4)
                pose = (np.asarray(pose[0], dtype=float).reshape(3), q / np.linalg.norm(q))
            self._pose_cache = (frame, pose)
        return self._pose_cache[1]

    def _in_window(self, kind: str, frame: int, handle: int) -> bool:
        start, end, handles = self._windows.get(kind, (0, -1, ()))
        return start < frame <= end and (not handles or handle in handles)

    def _reading(self, handle: int, frame: int, option: int):
        status = self.port_status[handle]
        if not status & ndi.PORT_ENABLED:
            return ndi.tool_reading(handle, ndi.DISABLED)
        pose = self._pose(frame)
        oov = self._in_window("out_of_volume", frame, handle)
        port = _TRACKING_PORT | (ndi.PORT_OUT_OF_VOLUME if oov else 0)
        hidden = oov and not option & ndi.REPLY_ALL_TRANSFORMS
        if pose is None or hidden or self._in_window("missing", frame, handle):
            return ndi.tool_reading(handle, ndi.MISSING, port_status=port, frame=frame)
        return ndi.tool_reading(handle, ndi.OK, pose[0], pose[1], self.rms_mm, port, frame)

    def tracking_frame(self, option: int = ndi.REPLY_TRANSFORMS) -> TrackingFrame:
        frame = self.current_frame()
        tools = tuple(self._reading(h, frame, option) for h in self.handles
                      if self.port_status[h] & ndi.PORT_INITIALIZED)
        return TrackingFrame(tools, 0)

    # ---- faults -------------------------------------------------------------------------------
    def inject(self, kind: str, **kw) -> None:
        """missing / out_of_volume (frames=None: from the next frame on; handle=None: every tool),
        corrupt_crc (replies=1), error (code=0x0C, replies=1), stall (seconds=None: for good),
        vanish (the port disappears; needs serve_aurora's binding)."""
        with self._lock:
            if kind in ("missing", "out_of_volume"):
                frames, handle = kw.get("frames"), kw.get("handle")
                now = self.current_frame()
                end = math.inf if frames is None else now + int(frames)
                self._windows[kind] = (now, end, () if handle is None else (int(handle),))
            elif kind == "corrupt_crc":
                self._corrupt_replies += int(kw.get("replies", 1))
            elif kind == "error":
                self._error_codes += [int(kw.get("code", 0x0C))] * int(kw.get("replies", 1))
            elif kind == "stall":
                seconds = kw.get("seconds")
                self._stall_until = math.inf if seconds is None else self.clock() + float(seconds)
            elif kind != "vanish":
                raise InputError(f"fault kind = {kind!r}: allowed {', '.join(FAULT_KINDS)}")
        if kind == "vanish":
            if self._vanish is None:
                raise InputError("vanish needs a port to close: use serve_aurora, or close the PtyServer")
            self._vanish()

    def _faulted(self, reply: bytes, binary: bool) -> bytes:
        """Apply pending reply faults: an ERRORxx instead of the reply, then a corrupted CRC."""
        if self._error_codes:
            reply, binary = ndi.encode_reply(f"ERROR{self._error_codes.pop(0):02X}"), False
        if self._corrupt_replies > 0:
            self._corrupt_replies -= 1
            end = len(reply) - (2 if binary else 5)
            wrong = bytes(b ^ 0x01 for b in reply[end:end + (2 if binary else 1)])
            reply = reply[:end] + wrong + reply[end + len(wrong):]
        return reply

    # ---- the line ------------------------------------------------------------------------------
    def _client_baud(self) -> int | None:
        return None if self._line_baud is None else self._line_baud()

    def _send(self, reply: bytes, baud: int) -> None:
        """Write `reply` as sent at `baud`: NULs (framing errors) if the client listens at another rate."""
        if self._write is None:
            return
        client = self._client_baud()
        if client is not None and client != baud:
            reply = b"\0" * max(1, len(reply) * min(client, baud) // max(client, baud))
        self._write(reply)

    def serial_break(self) -> None:
        """What the tracker does on a serial break (at any rate): power-on state at 9600 baud, then
        `RESET` + CRC, sent at 9600. A pty carries no break: call this where the break is seen."""
        with self._lock:
            self.breaks += 1
            self._buffer.clear()
            self._power_on()
            if self.clock() >= self._stall_until:
                self._send(ndi.encode_reply("RESET"), 9600)

    # ---- PtyServer handler --------------------------------------------------------------------
    def feed(self, data: bytes) -> None:
        """Bytes from the client: answer each CR-terminated command (none while stalled)."""
        with self._lock:
            client_baud = self._client_baud()
            if client_baud is not None and client_baud != self.baud:
                self.garbled_bytes += len(data)  # framing errors on a real line: nothing to answer
                self._buffer.clear()
                return
            self._buffer += data
            while (end := self._buffer.find(b"\r")) >= 0:
                line = bytes(self._buffer[:end])
                del self._buffer[:end + 1]
                if self.clock() < self._stall_until:
                    continue
                baud = self.baud  # the reply goes at the rate the command came at (COMM's OKAY too)
                self._send(self._faulted(*self._answer(line)), baud)
            if len(self._buffer) > MAX_LINE:  # no CR in sight: noise, not a command
                self.garbled_bytes += len(self._buffer)
                self._buffer.clear()

    def _answer(self, line: bytes) -> tuple[bytes, bool]:
        """(reply bytes, is binary). A tracker answers every bad command with an ERRORxx."""
        try:
            name, args = ndi.parse_command(line)
            self.commands.append(f"{name}:{args}")
            self.commands_received += 1
            if name not in _WITHOUT_INIT and not self.initialised:
                raise NDIError(0x10, name)
            handler = self._HANDLERS.get(name)
            if handler is None:
                raise NDIError(0x01, name)
            reply = handler(self, args)
        except NDIError as e:
            return ndi.encode_reply(f"ERROR{e.code:02X}"), False
        except Exception as e:  # pose_source failed: the tracker's "internal error"
            self.last_exception = e
            return ndi.encode_reply("ERROR1A"), False
        if isinstance(reply, bytes):
            return reply, True
        return ndi.encode_reply(reply), False

    # ---- commands -----------------------------------------------------------------------------
    def _handle_arg(self, args: str, name: str) -> int:
        if len(args) < 2:
            raise NDIError(0x07, name)
        try:
            handle = int(args[:2], 16)
        except ValueError:
            raise NDIError(0x08, name) from None
        if handle not in self.port_status:
            raise NDIError(0x08, name)
        return handle

    def _option(self, args: str, name: str, default: int) -> int:
        if args == "":
            return default
        if len(args) > 4 or not all(c in "0123456789ABCDEFabcdef" for c in args):
            raise NDIError(0x07, name)
        return int(args, 16)

    def _not_tracking(self, name: str) -> None:
        if self.tracking:
            raise NDIError(0x0C, name)

    def _cmd_init(self, args: str) -> str:
        self.initialised = True
        self._reinitialise()
        return "OKAY"

    def _cmd_reset(self, args: str) -> str:
        """Not an NDI command: the stand-in for a serial break that a client in another process can
        send over the pty (at the current rate); back to power-on state at 9600 baud."""
        self._power_on()
        return "RESET"

    def _cmd_comm(self, args: str) -> str:
        if len(args) != 5 or args[0] not in "01234567" or any(c not in "012" for c in args[1:]):
            raise NDIError(0x06, "COMM")
        self.baud = {code: baud for baud, code in ndi.COMM_BAUD_CODES.items()}[int(args[0])]
        return "OKAY"  # sent at the old rate; the new one holds from the next command

    def _cmd_phsr(self, args: str) -> str:
        which = self._option(args, "PHSR", 0x00)
        if which not in _PHSR_FILTERS:
            raise NDIError(0x23, "PHSR")
        return ndi.format_phsr([(h, s) for h, s in self.port_status.items() if _PHSR_FILTERS[which](s)])

    def _cmd_phf(self, args: str) -> str:
        self._not_tracking("PHF")
        del self.port_status[self._handle_arg(args, "PHF")]
        return "OKAY"

    def _cmd_pinit(self, args: str) -> str:
        self._not_tracking("PINIT")
        self.port_status[self._handle_arg(args, "PINIT")] |= ndi.PORT_INITIALIZED
        return "OKAY"

    def _cmd_pena(self, args: str) -> str:
        self._not_tracking("PENA")
        handle = self._handle_arg(args, "PENA")
        if args[2:] not in ("S", "D", "B"):
            raise NDIError(0x09, "PENA")
        if not self.port_status[handle] & ndi.PORT_INITIALIZED:
            raise NDIError(0x0E, "PENA")
        self.port_status[handle] |= ndi.PORT_ENABLED
        return "OKAY"

    def _cmd_tstart(self, args: str) -> str:
        self._not_tracking("TSTART")
        self.tracking = True
        return "OKAY"

    def _cmd_tstop(self, args: str) -> str:
        self.tracking = False
        return "OKAY"

    def _tracking_reply(self, args: str, name: str) -> TrackingFrame:
        if not self.tracking:
            raise NDIError(0x0C, name)
        option = self._option(args, name, ndi.REPLY_TRANSFORMS)
        if option not in (ndi.REPLY_TRANSFORMS, ndi.REPLY_TRANSFORMS | ndi.REPLY_ALL_TRANSFORMS):
            raise NDIError(0x23, f"{name} reply option {option:04X} is not emulated")
        return self.tracking_frame(option)

    def _cmd_tx(self, args: str) -> str:
        return ndi.format_tx(self._tracking_reply(args, "TX"))

    def _cmd_bx(self, args: str) -> bytes:
        return ndi.format_bx(self._tracking_reply(args, "BX"))

    def _cmd_beep(self, args: str) -> str:
        if args not in tuple("123456789"):
            raise NDIError(0x23, "BEEP")
        return "1"

    def _cmd_ver(self, args: str) -> str:
        # the layout of a tracker's VER:0 / VER:4 reply; clients read the "Freeze Tag:" line to tell
        # the firmware (scikit-surgerynditracker picks TX over BX by it) and "NDI S/N:" for the unit
        option = self._option(args, "VER", 0)
        if option > 5:
            raise NDIError(0x23, "VER")
        return (f"Aurora Control Unit (softcli emulator, no hardware)\nNDI S/N: {self.serial_number}\n"
                f"Freeze Tag:{self.freeze_tag}\nFreeze Date: 01/01/2026\nReply Option: {option}\n")

    _HANDLERS = {
        "INIT": _cmd_init, "RESET": _cmd_reset, "COMM": _cmd_comm, "PHSR": _cmd_phsr, "PHF": _cmd_phf,
        "PINIT": _cmd_pinit, "PENA": _cmd_pena, "TSTART": _cmd_tstart, "TSTOP": _cmd_tstop,
        "TX": _cmd_tx, "BX": _cmd_bx, "BEEP": _cmd_beep, "VER": _cmd_ver,
    }


def serve_aurora(pose_source, **kw) -> tuple[PtyServer, AuroraEmulator]:
    """Start an AuroraEmulator on a new pty; open server.path with AuroraClient. Close the server
    to make the port vanish (or emulator.inject("vanish"))."""
    emulator = AuroraEmulator(pose_source, **kw)
    server = PtyServer(emulator, name="aurora")
    emulator.bind(server.write, vanish=server.close, line_baud=server.line_baud)
    return server.start(), emulator
