"""The transport seam below the serial clients: the Teensy and Aurora clients against recorded exchanges.

Each exchange is (what the host must write, what the device answers), as pymeasure's
`expected_protocol` records them. The lines are taken from the protocol documents, not from the
clients' own framing: the Teensy's from docs/teensy-protocol.md's example exchanges (their
checksums as printed there), the Aurora's built with a CRC-16/ARC written here bit by bit from
docs/aurora.md and anchored to the document's own examples (INIT: -> E3A5, OKAY -> A896). A wrong
command fails at the write that is not the expected one; a corrupted reply and a missing one are
replayed as a device would send them (or not). No port, no emulator, no waiting.
"""
from __future__ import annotations

import numpy as np
import pytest
import serial

from softcli.errors import DeviceTimeout, InputError, ProtocolError
from softcli.rig import aurora as aurora_module
from softcli.rig.aurora import AuroraClient
from softcli.rig.teensy import TeensyClient, WatchdogVented
from softcli.rig.transport import BREAK, RecordedTransport, SerialTransport, Transport


# ----------------------------------------------------------------------------- framing, from the docs
def teensy_line(body: str) -> bytes:
    """docs/teensy-protocol.md: BODY*HH LF, HH the XOR of the body's bytes."""
    x = 0
    for b in body.encode("ascii"):
        x ^= b
    return f"{body}*{x:02X}\n".encode("ascii")


def crc16_arc(data: bytes) -> int:
    """docs/aurora.md: x^16+x^15+x^2+1 reflected (0xA001), initial value 0, bit by bit."""
    crc = 0
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def ndi_command(text: str) -> bytes:
    return text.encode() + b"%04X" % crc16_arc(text.encode()) + b"\r"


def ndi_reply(text: str) -> bytes:
    return text.encode() + b"%04X" % crc16_arc(text.encode()) + b"\r"


def test_the_framing_helpers_agree_with_the_documents():
    assert teensy_line("OK") == b"OK*04\n" and teensy_line("PING") == b"PING*10\n"  # the worked examples
    assert ndi_command("INIT:") == b"INIT:E3A5\r" and ndi_reply("OKAY") == b"OKAYA896\r"
    assert ndi_reply("RESET") == b"RESETBE6F\r"


# ----------------------------------------------------------------------------- the Teensy
OK = b"OK*04\n"
BRING_UP_1_0 = [(b"\n", None),  # the empty line that ends a half line: no reply
                (b"ID?*32\n", b"ID softcli-teensy 1.0.0 groups=3 pmax_bar=2.00*60\n"),
                (b"WDT 500*52\n", OK), (b"VENT*09\n", OK)]
CLOSE = [(b"VENT*09\n", OK)]


def teensy(exchanges, **kw) -> tuple[TeensyClient, RecordedTransport]:
    link = RecordedTransport(exchanges)
    return TeensyClient("recorded", [2.0, 2.0, 2.0], transport=link, **kw), link


def test_teensy_bring_up_set_read_and_close_as_the_protocol_document_shows():
    c, link = teensy(BRING_UP_1_0 + [(b"SET 1.20 0.50 0.00*7A\n", OK),
                                     (b"GET?*69\n", b"P 1.19 0.50 0.00 t=48213*37\n")] + CLOSE)
    c.open()
    assert (c.info.firmware, c.info.groups, c.info.pmax_bar, c.use_setr) == ("1.0.0", 3, 2.0, False)
    sent, measured = c.set_and_read([1.2, 0.5, 0.0])  # firmware 1.0: SET, then GET?
    assert np.allclose(sent, [1.2, 0.5, 0.0]) and np.allclose(measured, [1.19, 0.5, 0.0])
    assert c.last_device_ms == 48213 and c.pressurised
    c.close()  # vents first
    assert link.closed and not c.is_open
    link.assert_done()


def test_teensy_1_1_sets_and_reads_in_one_setr_exchange():
    ident = teensy_line("ID softcli-teensy 1.1.0 groups=3 pmax_bar=2.00 sn=0A1B2C3D")
    c, link = teensy([(b"\n", None), (b"ID?*32\n", ident), (b"WDT 500*52\n", OK), (b"VENT*09\n", OK),
                      (b"SETR 1.20 0.50 0.00*28\n", b"P 0.85 0.50 0.00 t=48190*3B\n")] + CLOSE)
    c.open()
    assert c.use_setr and c.info.extra == {"sn": "0A1B2C3D"}
    sent, measured = c.set_and_read([1.2, 0.5, 0.0])
    assert np.allclose(measured, [0.85, 0.5, 0.0]) and c.last_device_ms == 48190
    c.close()
    link.assert_done()


def test_teensy_a_reply_failing_its_checksum_is_resent_once_and_counted():
    c, link = teensy(BRING_UP_1_0 + [(b"SET 1.20 0.50 0.00*7A\n", b"OK*05\n"),  # corrupted: OK is *04
                                     (b"SET 1.20 0.50 0.00*7A\n", OK)] + CLOSE)
    c.open()
    c.set_pressures([1.2, 0.5, 0.0])
    assert c.retries == 1 and c.stats["garbled"] == 1
    c.close()
    link.assert_done()


def test_teensy_a_missing_reply_is_resent_within_the_budget():
    c, link = teensy(BRING_UP_1_0 + [(b"GET?*69\n", None), (b"GET?*69\n", b"P 0.00 0.00 0.00 t=51007*34\n")] + CLOSE)
    c.open()
    assert np.allclose(c.measured(), 0.0) and c.retries == 1 and c.stats["timeouts"] == 1
    c.close()
    link.assert_done()


def test_teensy_a_missing_reply_without_a_retry_budget_is_a_device_timeout():
    c, link = teensy(BRING_UP_1_0 + [(b"GET?*69\n", None)] + CLOSE, max_retries_per_s=0)
    c.open()
    with pytest.raises(DeviceTimeout, match=r"teensy on recorded: no reply to 'GET\?\*69' within 0.2 s"):
        c.measured()
    c.close()
    link.assert_done()


def test_teensy_a_watchdog_refusal_is_an_answer_never_resent():
    c, link = teensy(BRING_UP_1_0 + [(b"SET 0.80 0.80 0.80*74\n", b"ERR 5 watchdog vented*5D\n")] + CLOSE)
    c.open()
    with pytest.raises(WatchdogVented, match="ERR 5 watchdog vented"):
        c.set_pressures([0.8, 0.8, 0.8])
    c.close()  # the next exchange is the vent: the SET was not sent again
    link.assert_done()


def test_teensy_a_limit_above_the_device_is_refused_at_open_and_vented():
    link = RecordedTransport([(b"\n", None), (b"ID?*32\n", b"ID softcli-teensy 1.0.0 groups=3 pmax_bar=2.00*60\n"),
                              (b"VENT*09\n", OK)])  # no WDT: refused before it; the way out vents
    c = TeensyClient("recorded", [2.5, 2.0, 2.0], transport=link)
    with pytest.raises(InputError, match=r"limits_bar\[0\] = 2.5 bar .* exceeds the device's pressure_max_bar = 2.00"):
        c.open()
    link.assert_done()


def test_a_write_other_than_the_recorded_one_fails_naming_the_exchange():
    link = RecordedTransport([(b"\n", None), (b"ID?*32\n", b"ID softcli-teensy 1.0.0 groups=3 pmax_bar=2.00*60\n"),
                              (b"WDT 250*57\n", OK)])  # the client will send WDT 500
    c = TeensyClient("recorded", [2.0, 2.0, 2.0], transport=link)
    with pytest.raises(AssertionError, match=r"exchange 3: expected b'WDT 250\*57\\n', got b'WDT 500\*52\\n'"):
        c.open()


# ----------------------------------------------------------------------------- the Aurora
TX = ("01" "0A" "+10000+00000+00000+00000" "+001000-002000+011000" "+00050" "00000031" "0000002A" "\n" "0000")
AURORA_UP = [
    (ndi_command("COMM:50000"), ndi_reply("OKAY")),
    (ndi_command("VER:4"), ndi_reply("Aurora Control Unit\nFreeze Tag: 008.003\nNDI S/N: A2-00917\n")),
    (ndi_command("PHSR:01"), ndi_reply("00")),
    (ndi_command("PHSR:02"), ndi_reply("010A001")),
    (ndi_command("PINIT:0A"), ndi_reply("OKAY")),
    (ndi_command("PHSR:02"), ndi_reply("00")),
    (ndi_command("PHSR:03"), ndi_reply("010A011")),
    (ndi_command("PENA:0AD"), ndi_reply("OKAY")),
    (ndi_command("PHSR:04"), ndi_reply("010A031")),
    (ndi_command("TSTART:"), ndi_reply("OKAY")),
]
AURORA_DOWN = [(ndi_command("TSTOP:"), ndi_reply("OKAY")), (ndi_command("COMM:00000"), ndi_reply("OKAY"))]


@pytest.fixture
def no_settle(monkeypatch):
    monkeypatch.setattr(aurora_module, "INIT_SETTLE_S", 0.0)


def aurora(exchanges, **kw) -> tuple[AuroraClient, RecordedTransport]:
    link = RecordedTransport(exchanges, baudrate=9600, timeout=0.5)
    return AuroraClient("recorded", transport=link, **kw), link


def check_frame(frame):
    assert frame.frame == 0x2A and [t.handle for t in frame.tools] == [0x0A]


def test_aurora_bring_up_poll_and_close(no_settle):
    c, link = aurora([(ndi_command("INIT:"), ndi_reply("OKAY"))] + AURORA_UP
                     + [(ndi_command("TX:0001"), ndi_reply(TX))] + AURORA_DOWN)
    c.open()
    assert c.found_at == "9600 baud" and link.bauds == [115200]  # COMM, then the local port
    assert c.serial_number == "A2-00917" and c.handles == [0x0A]
    frame = c.next_frame()
    check_frame(frame)
    s = c.sample(frame, t=0.0)
    assert s.valid and np.allclose(s.position, [0.010, -0.020, 0.110]) and np.allclose(s.quaternion, [1, 0, 0, 0])
    c.close()
    link.assert_done()


def test_aurora_left_at_115200_is_found_there(no_settle):
    c, link = aurora([(ndi_command("INIT:"), None),  # deaf at 9600
                      (ndi_command("INIT:"), ndi_reply("OKAY"))] + AURORA_UP + AURORA_DOWN)
    c.open()
    assert c.found_at == "115200 baud" and link.bauds == [115200]
    c.close()
    link.assert_done()


def test_aurora_found_after_a_serial_break(no_settle):
    c, link = aurora([(ndi_command("INIT:"), None), (ndi_command("INIT:"), None),
                      (BREAK, ndi_reply("RESET")), (ndi_command("INIT:"), ndi_reply("OKAY"))] + AURORA_UP + AURORA_DOWN)
    c.open()
    assert c.found_at == "break" and link.bauds == [115200, 9600, 115200]
    c.close()
    link.assert_done()


def test_aurora_a_reply_failing_its_crc_is_polled_again(no_settle):
    bad = bytearray(ndi_reply(TX))
    bad[-2] = ord("0") if bad[-2] != ord("0") else ord("1")  # one CRC digit changed
    c, link = aurora([(ndi_command("INIT:"), ndi_reply("OKAY"))] + AURORA_UP
                     + [(ndi_command("TX:0001"), bytes(bad)), (ndi_command("TX:0001"), ndi_reply(TX))] + AURORA_DOWN)
    c.open()
    check_frame(c.poll())
    assert c.retries == 1 and "CRC" in c.retry_log[-1][1]
    c.close()
    link.assert_done()


def test_aurora_a_missing_reply_is_polled_again_or_times_out_without_a_budget(no_settle):
    c, link = aurora([(ndi_command("INIT:"), ndi_reply("OKAY"))] + AURORA_UP
                     + [(ndi_command("TX:0001"), None), (ndi_command("TX:0001"), ndi_reply(TX))] + AURORA_DOWN)
    c.open()
    check_frame(c.poll())
    assert c.retries == 1
    c.close()
    link.assert_done()
    c, link = aurora([(ndi_command("INIT:"), ndi_reply("OKAY"))] + AURORA_UP
                     + [(ndi_command("TX:0001"), None)] + AURORA_DOWN, retries_per_s=0)
    c.open()
    with pytest.raises(DeviceTimeout, match="aurora on recorded: no complete reply within 0.5 s"):
        c.poll()
    c.close()
    link.assert_done()


def test_aurora_an_error_reply_is_an_ndi_error_not_retried(no_settle):
    c, link = aurora([(ndi_command("INIT:"), ndi_reply("OKAY"))] + AURORA_UP
                     + [(ndi_command("TX:0001"), ndi_reply("ERROR0C"))] + AURORA_DOWN)
    c.open()
    with pytest.raises(ProtocolError, match="0C"):
        c.poll()
    assert c.retries == 0
    c.close()
    link.assert_done()


# ----------------------------------------------------------------------------- the pyserial transport
def test_the_serial_transport_is_pyserial_underneath():
    port = serial.serial_for_url("loop://", timeout=0.05)
    t = SerialTransport(port)
    assert isinstance(t, Transport) and isinstance(RecordedTransport([]), Transport)
    t.write(b"stale\n")
    t.reset_input()  # pyserial's reset_input_buffer
    t.write(b"OK*04\nrest")
    assert t.read_until(b"\n", 66) == b"OK*04\n" and t.in_waiting == 4 and t.read(4) == b"rest"
    assert t.read(1) == b""  # the timeout ran out: pyserial returns what it has
    t.timeout = 0.01
    assert port.timeout == 0.01
    t.close()
    with pytest.raises(serial.SerialException):  # pyserial's own exception, unchanged
        t.read(1)


class _CountingPort:
    """A loop:// port that counts its reads (pyserial's read_until makes one per byte)."""

    def __init__(self, timeout):
        self._port = serial.serial_for_url("loop://", timeout=timeout)
        self.reads = 0

    def __getattr__(self, name):
        return getattr(self._port, name)

    def read(self, size=1):
        self.reads += 1
        return self._port.read(size)


def test_the_serial_transport_reads_a_line_in_chunks_not_byte_by_byte():
    """Each read gives up the GIL; a reader thread waits for it again after every one while another
    thread computes (~5 ms each), so a 30-byte reply read a byte at a time outlasted its 0.2 s."""
    line = b"P 0.60 0.00 0.00 t=131900*5A\n"
    port = _CountingPort(timeout=0.05)
    t = SerialTransport(port)
    port.write(line + b"P 0.61")
    assert t.read_until(b"\n", 66) == line and port.reads == 1
    assert t.in_waiting == 6  # read past the terminator, kept
    assert t.read_until(b"\n", 66) == b"P 0.61"  # no terminator within the timeout: what came
    port.write(line)
    assert t.read_until(b"\n", 10) == line[:10] and t.read(3) == line[10:13]  # size bounds it
    t.reset_input()
    assert t.in_waiting == 0 and t.read(1) == b""


def test_a_reader_thread_gets_whole_lines_while_the_main_thread_computes():
    """The failure the chunked read mends, on a real pty: a thread reads ten 29-byte replies while
    this thread spins in pure Python. Read a byte per call (pyserial's read_until) it got 8-21 bytes
    of each within the 0.2 s timeout on this 2-core machine; chunked, each whole line."""
    import os
    import threading

    master, slave = os.openpty()
    port = serial.Serial(os.ttyname(slave), 115200, timeout=0.2)
    t = SerialTransport(port)
    line = b"P 0.60 0.00 0.00 t=131900*5A\n"
    got = []

    def reader():
        for _ in range(10):
            os.write(master, line)
            got.append(t.read_until(b"\n", 66))

    th = threading.Thread(target=reader)
    th.start()
    x = 0
    while th.is_alive():  # the busy main thread: a first forward, a numba compilation
        x += 1
    t.close()
    os.close(master)
    os.close(slave)
    assert got == [line] * 10
