"""NDI Combined API framing and replies, as the Aurora speaks them: pure functions, no I/O.

Pure so that one piece of code frames what the client sends, checks what the tracker answers and
builds what the emulator answers, and so that it can be fuzzed without a port. The layouts follow
NDI's public C library ndicapi (ndicapi.cxx: CalcCRC16, ndiCommandVA, ndiTXHelper, ndiBXHelper,
ndiGetTXTransform, ndiGetPHSRHandle; ndicapi.h for the status bits; ndicapi_serial for the BX
length rule). Millimetres exist only in this NDI layer, in names that end in `_mm`.

Every parser raises only ProtocolError (or its subclass NDIError for an ERRORxx reply): a reply
that cannot be trusted must never reach the controller as numbers, and must never crash it with
an IndexError or struct.error either.
"""
from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, ProtocolError

# ---- constants (ndicapi.h) ------------------------------------------------------------------
PORT_OCCUPIED = 0x0001
PORT_INITIALIZED = 0x0010
PORT_ENABLED = 0x0020
PORT_OUT_OF_VOLUME = 0x0040  # NDI_OUT_OF_VOLUME
PORT_PARTIALLY_OUT_OF_VOLUME = 0x0080  # NDI_PARTIALLY_IN_VOLUME: a warning, not a fault

REPLY_TRANSFORMS = 0x0001  # NDI_XFORMS_AND_STATUS
REPLY_ALL_TRANSFORMS = 0x0800  # also report transforms that are out of volume (flagged)

BX_START = 0xA5C4  # sent little-endian: C4 A5
BX_VALID, BX_MISSING, BX_DISABLED = 0x01, 0x02, 0x04  # BX handle status byte (NDI API guide)

OK, MISSING, DISABLED = "OK", "MISSING", "DISABLED"

# COMM:<baud code><data bits><parity><stop bits><handshake> (ndiCOMMHelper's convert_baud table)
COMM_BAUD_CODES = {9600: 0, 14400: 1, 19200: 2, 38400: 3, 57600: 4, 115200: 5, 921600: 6, 1228739: 7}

# NDI's meaning of the common ERRORxx codes (ndicapi's ndiErrorString, indexed by the code)
ERROR_MEANINGS = {
    0x01: "invalid command",
    0x02: "command too long",
    0x03: "command too short",
    0x04: "invalid CRC calculated for command",
    0x05: "time-out on command execution",
    0x06: "unable to set up new communication parameters",
    0x07: "incorrect number of command parameters",
    0x08: "invalid port handle selected",
    0x09: "invalid tracking priority selected (must be S, D or B)",
    0x0A: "invalid LED selected",
    0x0B: "invalid LED state selected",
    0x0C: "command is invalid while in the current mode",
    0x0D: "no tool assigned to the selected port handle",
    0x0E: "selected port handle not initialized",
    0x0F: "selected port handle not enabled",
    0x10: "system not initialized",
    0x11: "unable to stop tracking",
    0x12: "unable to start tracking",
    0x13: "unable to initialize tool-in-port",
    0x14: "invalid field generator characterization parameters",
    0x15: "unable to initialize the measurement system",
    0x1A: "internal measurement system error",
    0x23: "command parameter out of range",
    0x29: "SCU hardware has changed state; a card has been removed or added",
    0x2B: "requested handle has not been allocated",
    0x2C: "requested handle has become unoccupied",
    0x2D: "all handles have been allocated",
    0xF4: "unable to erase flash EPROM",
    0xF5: "unable to write flash EPROM",
    0xF6: "unable to read flash EPROM",
}


class NDIError(ProtocolError):
    """The tracker answered ERRORxx: `code` is NDI's number, `meaning` its text.

    The emulator raises it too, to say which ERRORxx a real tracker would answer.
    """

    def __init__(self, code: int, context: str = ""):
        self.code = code
        self.meaning = ERROR_MEANINGS.get(code, "unrecognized error code")
        where = f" ({context})" if context else ""
        super().__init__(f"Aurora replied ERROR{code:02X}: {self.meaning}{where}")


# ---- records --------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ToolReading:
    """One port handle in one tracker frame, in the tracker frame (mm, unit quaternion w,x,y,z).

    A MISSING, DISABLED or out-of-volume tool is a reading, not an exception: the caller flags the
    sample and decides how long it can live without the tool.
    """

    handle: int
    status: str  # OK | MISSING | DISABLED
    position_mm: np.ndarray | None
    quaternion: np.ndarray | None  # (w, x, y, z)
    rms_mm: float
    port_status: int
    frame: int
    out_of_volume: bool

    @property
    def ok(self) -> bool:
        """A pose the controller may use: reported and inside the measurement volume."""
        return self.status == OK and not self.out_of_volume


@dataclass(frozen=True, eq=False)
class TrackingFrame:
    """Everything one TX or BX reply says: the tools and the 16-bit system status."""

    tools: tuple[ToolReading, ...]
    system_status: int

    @property
    def frame(self) -> int:
        """The tracker's frame number (the newest over the handles; 0 when none reports one)."""
        return max((t.frame for t in self.tools), default=0)

    def tool(self, handle: int) -> ToolReading | None:
        return next((t for t in self.tools if t.handle == handle), None)


def tool_reading(handle: int, status: str, position_mm=None, quaternion=None, rms_mm: float = math.nan,
                 port_status: int = 0, frame: int = 0) -> ToolReading:
    """Build a ToolReading; out_of_volume always comes from the port status bit, in one place."""
    pos = None if position_mm is None else np.asarray(position_mm, dtype=float).reshape(3)
    quat = None if quaternion is None else np.asarray(quaternion, dtype=float).reshape(4)
    return ToolReading(handle, status, pos, quat, float(rms_mm), int(port_status), int(frame),
                       bool(port_status & PORT_OUT_OF_VOLUME))


# ---- CRC and command framing ----------------------------------------------------------------
def _crc_table() -> tuple[int, ...]:
    """Byte table of the reflected polynomial x^16+x^15+x^2+1 (0xA001): CRC-16/ARC, as CalcCRC16."""
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data: bytes) -> int:
    """NDI's CRC-16 (initial 0): crc16(b"INIT:") == 0xE3A5, crc16(b"OKAY") == 0xA896."""
    crc = 0
    for b in data:
        crc = (crc >> 8) ^ _CRC_TABLE[(crc ^ b) & 0xFF]
    return crc


_NAME = re.compile(r"[A-Z0-9]+")
_HEX = re.compile(r"[0-9A-Fa-f]+")
_SIGNED = re.compile(r"[+-][0-9]+")


def frame_command(cmd: str) -> bytes:
    """`INIT:` -> b"INIT:E3A5\\r". Only the colon form carries a CRC (ndiCommandVA's rule)."""
    if not cmd.isascii() or "\r" in cmd or not _NAME.match(cmd):
        raise InputError(f"NDI command {cmd!r}: must be ASCII, start with an upper-case name, no CR")
    data = cmd.encode("ascii")
    name_end = _NAME.match(cmd).end()
    if cmd[name_end:name_end + 1] == ":":
        data += b"%04X" % crc16(data)
    return data + b"\r"


def parse_command(line: bytes) -> tuple[str, str]:
    """Inverse of frame_command (CR stripped): (name, arguments). The emulator's side.

    Raises NDIError with the code a tracker answers: 04 for a bad CRC, 01 for no command at all.
    """
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError:
        raise NDIError(0x01, "non-ASCII command") from None
    m = _NAME.match(text)
    if not m:
        raise NDIError(0x01, f"no command name in {text[:20]!r}")
    name, rest = m.group(), text[m.end():]
    if rest.startswith(":"):
        if len(rest) < 5 or not _HEX.fullmatch(rest[-4:]) or int(rest[-4:], 16) != crc16(line[:-4]):
            raise NDIError(0x04, name)
        return name, rest[1:-4]
    if rest.startswith(" ") or rest == "":
        return name, rest[1:]
    raise NDIError(0x01, f"{text[:20]!r}")


def encode_reply(text: str) -> bytes:
    """A text reply as the tracker sends it: text, 4 hex digits of CRC, CR."""
    data = text.encode("ascii")
    return data + b"%04X\r" % crc16(data)


def comm_command(baud: int) -> str:
    """COMM for `baud`, 8N1, no handshake: 115200 -> "COMM:50000"."""
    if baud not in COMM_BAUD_CODES:
        raise InputError(f"Aurora baud = {baud}: allowed {sorted(COMM_BAUD_CODES)}")
    return f"COMM:{COMM_BAUD_CODES[baud]}0000"


# ---- field helpers --------------------------------------------------------------------------
def _ascii(raw: bytes, what: str) -> str:
    try:
        return raw.decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError(f"{what}: non-ASCII bytes in {raw[:24]!r}") from None


def _hex(text: str, what: str, width: int) -> int:
    """Exactly `width` hex digits: int(…, 16) alone would accept ' 1', '+1', '1_0'."""
    if len(text) != width or not _HEX.fullmatch(text):
        raise ProtocolError(f"{what}: expected {width} hex digits, got {text[:24]!r}")
    return int(text, 16)


def _signed(text: str, scale: float, what: str) -> float:
    if not _SIGNED.fullmatch(text):
        raise ProtocolError(f"{what}: expected a sign and digits, got {text!r}")
    return int(text) * scale


def _signed_field(value: float, scale: float, width: int, what: str) -> str:
    n = round(value / scale)
    if abs(n) >= 10 ** (width - 1):
        raise InputError(f"{what} = {value:g}: does not fit the {width}-character TX field")
    return f"{n:+0{width}d}"


def _checked_pose(handle: int, quaternion, position_mm, rms_mm: float):
    """Refuse a pose no tracker would send: non-finite numbers or a quaternion far from unit."""
    values = [*quaternion, *position_mm, rms_mm]
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError(f"handle {handle:02X}: non-finite pose {values}")
    norm = math.sqrt(sum(q * q for q in quaternion))
    if abs(norm - 1.0) > 0.01:
        raise ProtocolError(f"handle {handle:02X}: quaternion norm {norm:.4f}, not a rotation")
    return quaternion, position_mm, rms_mm


# ---- text replies ---------------------------------------------------------------------------
def check_reply(raw: bytes) -> str:
    """Verify and strip the CRC (and CR) of a text reply; ERRORxx becomes an NDIError."""
    if len(raw) < 5 or not raw.endswith(b"\r"):
        raise ProtocolError(f"reply {raw[:24]!r}: too short or not terminated by CR")
    body = raw[:-5]
    sent = _hex(_ascii(raw[-5:-1], "reply CRC"), "reply CRC", 4)
    computed = crc16(body)
    if sent != computed:
        raise ProtocolError(f"reply CRC mismatch: reply says {sent:04X}, computed {computed:04X} "
                            f"over {body[:24]!r}")
    text = _ascii(body, "reply")
    if text.startswith("ERROR"):
        raise NDIError(_hex(text[5:], "error code", 2))
    return text


def parse_serial_number(ver_text: str) -> str | None:
    """The unit's serial number from a VER reply (CRC stripped): the value of its "NDI S/N:" line,
    as NDI's VER:0/VER:4 replies carry it; None when there is no such line or it is empty."""
    for line in ver_text.splitlines():
        if line.startswith("NDI S/N:"):
            return line.split(":", 1)[1].strip() or None
    return None


def parse_phsr(text: str) -> list[tuple[int, int]]:
    """PHSR reply -> [(port handle, 3-hex handle status)]: 2 hex count, then 5 chars per handle."""
    count = _hex(text[:2], "PHSR handle count", 2)
    if len(text) != 2 + 5 * count:
        raise ProtocolError(f"PHSR reply: {count} handles announced in {len(text)} characters")
    return [(_hex(text[i:i + 2], "PHSR handle", 2), _hex(text[i + 2:i + 5], "PHSR status", 3))
            for i in range(2, len(text), 5)]


def format_phsr(entries) -> str:
    return f"{len(entries):02X}" + "".join(f"{h:02X}{s & 0xFFF:03X}" for h, s in entries)


def _tx_status_frame(text: str, handle: int) -> tuple[int, int]:
    if len(text) != 16:
        raise ProtocolError(f"TX handle {handle:02X}: port status and frame need 16 characters, got {text!r}")
    return _hex(text[:8], "TX port status", 8), _hex(text[8:], "TX frame number", 8)


def _tx_transform(body: str, handle: int):
    """51 characters: 4 x (sign + 5 digits) x1e-4, 3 x (sign + 6 digits) x0.01 mm, error x1e-4."""
    q = [_signed(body[i:i + 6], 1e-4, "TX quaternion") for i in (0, 6, 12, 18)]
    p = [_signed(body[24 + 7 * i:31 + 7 * i], 1e-2, "TX position") for i in range(3)]
    return _checked_pose(handle, q, p, _signed(body[45:51], 1e-4, "TX error"))


def _tx_handle(block: str) -> ToolReading | None:
    """One LF-terminated handle block of a TX:0001 reply; None for an UNOCCUPIED handle."""
    handle = _hex(block[:2], "TX port handle", 2)
    rest = block[2:]
    if rest == "UNOCCUPIED":
        return None
    if rest == DISABLED:  # ndicapi also accepts port status and frame after DISABLED
        return tool_reading(handle, DISABLED)
    for word in (MISSING, DISABLED):
        if rest.startswith(word):
            port, frame = _tx_status_frame(rest[len(word):], handle)
            return tool_reading(handle, word, port_status=port, frame=frame)
    if len(rest) != 51 + 16:
        raise ProtocolError(f"TX handle {handle:02X}: {len(rest)} characters, a transform block has 67")
    q, p, rms = _tx_transform(rest[:51], handle)
    port, frame = _tx_status_frame(rest[51:], handle)
    return tool_reading(handle, OK, p, q, rms, port, frame)


def parse_tx(text: str) -> TrackingFrame:
    """TX:0001 (or 0801) reply text: 2 hex count, LF-terminated handle blocks, 4 hex system status."""
    count = _hex(text[:2], "TX handle count", 2)
    parts = text[2:].split("\n")
    if len(parts) != count + 1:
        raise ProtocolError(f"TX reply: {count} handles announced, {len(parts) - 1} found")
    tools = tuple(r for r in map(_tx_handle, parts[:-1]) if r is not None)
    return TrackingFrame(tools, _hex(parts[-1], "TX system status", 4))


def _format_tx_handle(t: ToolReading) -> str:
    head = f"{t.handle:02X}"
    if t.status == DISABLED:
        return head + DISABLED
    tail = f"{t.port_status:08X}{t.frame:08X}"
    if t.status == MISSING:
        return head + MISSING + tail
    q = "".join(_signed_field(v, 1e-4, 6, "quaternion") for v in t.quaternion)
    p = "".join(_signed_field(v, 1e-2, 7, "position_mm") for v in t.position_mm)
    return head + q + p + _signed_field(t.rms_mm, 1e-4, 6, "rms_mm") + tail


def format_tx(frame: TrackingFrame) -> str:
    """The TX:0001 reply text (no CRC) for `frame`, quantised as the tracker does."""
    blocks = "".join(_format_tx_handle(t) + "\n" for t in frame.tools)
    return f"{len(frame.tools):02X}{blocks}{frame.system_status & 0xFFFF:04X}"


# ---- binary replies (BX) --------------------------------------------------------------------
_BX_HEADER = struct.Struct("<HH")  # start sequence, body length
_U16 = struct.Struct("<H")


def bx_body_length(header: bytes) -> int:
    """From the 6-byte BX header: verify start sequence and header CRC, return the body length.

    The client reads body + 2 CRC bytes next (ndicapi: reply length + 8 bytes in all).
    """
    if len(header) != 6:
        raise ProtocolError(f"BX header: {len(header)} bytes, expected 6")
    start, length = _BX_HEADER.unpack_from(header)
    if start != BX_START:
        raise ProtocolError(f"BX header: start sequence {start:04X}, expected {BX_START:04X}")
    if _U16.unpack_from(header, 4)[0] != crc16(header[:4]):
        raise ProtocolError("BX header CRC mismatch")
    return length


def split_bx(raw: bytes) -> bytes:
    """Verify a whole BX reply (header, header CRC, body, body CRC) and return its body."""
    length = bx_body_length(raw[:6])
    if len(raw) != 6 + length + 2:
        raise ProtocolError(f"BX reply: {len(raw)} bytes, header announces {6 + length + 2}")
    body = raw[6:-2]
    sent, computed = _U16.unpack_from(raw, len(raw) - 2)[0], crc16(body)
    if sent != computed:
        raise ProtocolError(f"BX body CRC mismatch: reply says {sent:04X}, computed {computed:04X}")
    return body


def wrap_bx(body: bytes) -> bytes:
    header = _BX_HEADER.pack(BX_START, len(body))
    return header + _U16.pack(crc16(header)) + body + _U16.pack(crc16(body))


class _Cursor:
    """Reads little-endian fields off a BX body; running short is a ProtocolError, not struct.error."""

    def __init__(self, data: bytes):
        self.data, self.at = data, 0

    def take(self, fmt: str) -> tuple:
        size = struct.calcsize(fmt)
        if self.at + size > len(self.data):
            raise ProtocolError(f"BX reply truncated at byte {self.at} of {len(self.data)}")
        values = struct.unpack_from(fmt, self.data, self.at)
        self.at += size
        return values

    def expect_end(self) -> None:
        if self.at != len(self.data):
            raise ProtocolError(f"BX reply: {len(self.data) - self.at} unexpected trailing bytes")


_BX_STATUS = {BX_VALID: OK, BX_MISSING: MISSING, BX_DISABLED: DISABLED}


def _bx_handle(cur: _Cursor) -> ToolReading:
    """Handle, status byte; for VALID 8 float32 (q0 qx qy qz tx ty tz error); unless DISABLED,
    port status and frame as uint32 (ndiBXHelper)."""
    handle, code = cur.take("<BB")
    if code not in _BX_STATUS:
        raise ProtocolError(f"BX handle {handle:02X}: status byte {code:02X}, expected 01, 02 or 04")
    if code == BX_DISABLED:
        return tool_reading(handle, DISABLED)
    pose = None
    if code == BX_VALID:
        v = cur.take("<8f")
        pose = _checked_pose(handle, list(v[:4]), list(v[4:7]), v[7])
    port, frame = cur.take("<II")
    if pose is None:
        return tool_reading(handle, MISSING, port_status=port, frame=frame)
    return tool_reading(handle, OK, pose[1], pose[0], pose[2], port, frame)


def parse_bx(raw: bytes) -> TrackingFrame:
    """A whole BX:0001 reply (binary, or ERRORxx text, which the tracker sends for BX too)."""
    if raw[:5] == b"ERROR":
        check_reply(raw)
        raise ProtocolError(f"BX reply {raw[:24]!r}: an error reply that names no error")
    cur = _Cursor(split_bx(raw))
    (count,) = cur.take("<B")
    tools = tuple(_bx_handle(cur) for _ in range(count))
    (system,) = cur.take("<H")
    cur.expect_end()
    return TrackingFrame(tools, system)


def format_bx(frame: TrackingFrame) -> bytes:
    """The BX:0001 reply for `frame` (float32 fields), framed and CRC'd."""
    codes = {OK: BX_VALID, MISSING: BX_MISSING, DISABLED: BX_DISABLED}
    body = bytearray(struct.pack("<B", len(frame.tools)))
    for t in frame.tools:
        body += struct.pack("<BB", t.handle, codes[t.status])
        if t.status == OK:
            body += struct.pack("<8f", *t.quaternion, *t.position_mm, t.rms_mm)
        if t.status != DISABLED:
            body += struct.pack("<II", t.port_status, t.frame)
    body += _U16.pack(frame.system_status & 0xFFFF)
    return wrap_bx(bytes(body))
