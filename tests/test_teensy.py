"""The Teensy regulator link: framing, the client against the emulator over a real pty, the
watchdog safety rule, injected faults, and fuzzing of both parsers (docs/teensy-protocol.md)."""
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from softcli.errors import DeviceLost, DeviceTimeout, HardwareError, InputError, ProtocolError
from softcli.rig.teensy import (GarbledLine, TeensyClient, WatchdogVented, checksum, expect, frame,
                                parse_reply, unframe)
from softcli.rig.teensy_emulator import TeensyEmulator, serve_teensy

FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


class FakeClock:
    """A clock the test moves by hand, so watchdog and lag tests need no sleeping."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.fixture
def served():
    server, emulator = serve_teensy()
    yield server, emulator
    server.close()


def connect(served, limits=(2.0, 2.0, 2.0), **kw):
    server, _ = served
    return TeensyClient(server.path, list(limits), **kw).open()


@pytest.fixture
def client(served):
    c = connect(served, watchdog_ms=5000)  # long: a pause of a busy test machine must not vent it
    yield c
    c.close()


def replies(emulator):
    """Everything the emulator answered so far, parsed, and the outbox emptied."""
    out = [parse_reply(line) for line in emulator.outbox]
    emulator.outbox.clear()
    return out


def send(emulator, *commands):
    for command in commands:
        emulator.feed(frame(command))
    return replies(emulator)


# ---- framing -------------------------------------------------------------------------------------
def test_checksum_is_the_xor_of_the_body_bytes_worked_by_hand():
    assert 0x4F ^ 0x4B == 0x04  # "O" ^ "K"
    assert checksum("OK") == 0x04
    assert frame("OK") == b"OK*04\n"
    assert checksum("PING") == 0x50 ^ 0x49 ^ 0x4E ^ 0x47 == 0x10
    assert unframe(b"PING*10\r\n") == "PING"  # CR LF accepted
    assert unframe(b"SET 1.20 0.50 0.00*7a\n") == "SET 1.20 0.50 0.00"  # hex in either case


@given(st.sampled_from(["SET 1.20 0.50 0.00", "P 0.80 0.79 0.80 t=52210", "OK", "GET?"]),
       st.data())
@FUZZ
def test_any_single_changed_body_byte_fails_the_checksum(body, data):
    i = data.draw(st.integers(0, len(body) - 1))
    new = data.draw(st.integers(0, 255).filter(lambda b: b != ord(body[i])))
    line = bytearray(frame(body))
    line[i] = new
    with pytest.raises(GarbledLine):
        unframe(bytes(line))


# ---- bring-up and control --------------------------------------------------------------------------
def test_bring_up_identifies_the_device_and_sets_the_watchdog(served):
    _, emulator = served
    with TeensyClient(served[0].path, [1.5, 1.5, 1.5], watchdog_ms=300) as c:
        assert (c.info.groups, c.info.pmax_bar, c.info.firmware) == (3, 2.0, "1.1.0")
        assert c.info.extra["sn"] == f"{emulator.serial_number:08X}" and c.use_setr
        assert emulator.watchdog_ms == 300
        assert emulator.vent_reasons == ["power-up", "command"]  # open() starts from a known state


def test_set_then_get_round_trips_on_the_regulators_0_01_bar_grid(client, served):
    _, emulator = served
    sent = client.set_pressures([1.234, 0.5, 0.006])
    np.testing.assert_allclose(sent, [1.23, 0.50, 0.01])
    assert emulator.setpoint_bar == [1.23, 0.5, 0.01]
    time.sleep(0.4)  # 8 time constants of the 50 ms lag
    measured = client.measured()
    np.testing.assert_allclose(measured, sent, atol=1e-9)
    assert np.allclose(measured * 100, np.round(measured * 100))
    assert client.last_device_ms > 0


def test_commands_are_clamped_to_the_configured_limits_not_refused(served):
    c = connect(served, limits=(1.5, 1.0, 1.555))
    try:
        np.testing.assert_allclose(c.set_pressures([1.8, -0.2, 2.0]), [1.5, 0.0, 1.55])
        assert c.last_clamped and c.clamp_count == 1
        assert served[1].setpoint_bar == [1.5, 0.0, 1.55]  # rounding never carries above a limit
        c.set_pressures([0.3, 0.3, 0.3])
        assert not c.last_clamped and c.clamp_count == 1
        with pytest.raises(InputError):
            c.set_pressures([0.3, float("nan"), 0.3])
    finally:
        c.close()


def test_a_limit_above_the_device_maximum_is_refused_naming_value_and_device_max(served):
    with pytest.raises(InputError) as err:
        connect(served, limits=(2.0, 2.5, 2.0), limits_field="teensy.pressure_max_bar")
    message = str(err.value)
    assert "teensy.pressure_max_bar[1] = 2.5 bar (group 2)" in message and "pressure_max_bar = 2.00" in message
    with pytest.raises(InputError, match="groups=3"):
        connect(served, limits=(1.0, 1.0))


def test_bad_client_settings_are_input_errors():
    with pytest.raises(InputError, match="watchdog_ms"):
        TeensyClient("/dev/null", [1.0] * 3, watchdog_ms=20)
    with pytest.raises(InputError, match="limits_bar"):
        TeensyClient("/dev/null", [1.0, -1.0, 1.0])


# ---- the watchdog -------------------------------------------------------------------------------
def test_watchdog_vents_when_the_client_goes_quiet_and_refuses_the_next_set_once(served):
    _, emulator = served
    c = connect(served, watchdog_ms=150)
    try:
        c.set_pressures([1.0, 1.0, 1.0])
        time.sleep(0.4)
        assert emulator.last_vent_reason == "watchdog" and emulator.setpoint_bar == [0.0] * 3
        with pytest.raises(WatchdogVented, match="ERR 5 watchdog vented"):
            c.set_pressures([1.0, 1.0, 1.0])
        c.set_pressures([1.0, 1.0, 1.0])  # the refusal cleared the latch
        assert emulator.setpoint_bar == [1.0] * 3
    finally:
        c.close()


def test_regular_commands_keep_the_watchdog_from_venting(served):
    _, emulator = served
    c = connect(served, watchdog_ms=500)  # commands every ~50 ms: 10x margin on a busy machine
    try:
        c.set_pressures([0.5, 0.5, 0.5])
        for i in range(12):
            time.sleep(0.05)
            c.ping() if i % 2 else c.measured()
        assert "watchdog" not in emulator.vent_reasons
        assert emulator.setpoint_bar == [0.5] * 3
    finally:
        c.close()


def test_emulator_watchdog_rule_on_a_fake_clock():
    clock = FakeClock()
    emulator = TeensyEmulator(clock=clock)
    clock.now += 10.0
    emulator.tick()
    assert emulator.vent_reasons == ["power-up"]  # not armed: nothing to vent
    assert [r.kind for r in send(emulator, "SET 1.00 1.00 1.00")] == ["OK"]
    clock.now += 0.499
    emulator.tick()
    assert emulator.armed
    clock.now += 0.001
    emulator.tick()
    assert emulator.last_vent_reason == "watchdog" and emulator.latched
    got = send(emulator, "GET?", "PING", "SET 1.00 1.00 1.00", "SET 1.00 1.00 1.00")
    assert [r.kind for r in got] == ["P", "OK", "ERR", "OK"] and got[2].code == 5
    clock.now += 1.0
    emulator.feed(frame("SET 0.50 0.50 0.50"))  # the silence is judged before the command
    assert emulator.last_vent_reason == "watchdog" and replies(emulator)[0].code == 5
    assert [r.kind for r in send(emulator, "VENT", "SET 0.50 0.50 0.50")] == ["OK", "OK"]


def test_emulator_regulators_lag_their_setpoint_by_50_ms():
    clock = FakeClock()
    emulator = TeensyEmulator(clock=clock)
    send(emulator, "SET 1.00 0.00 2.00")
    clock.now += 0.05
    p = send(emulator, "GET?")[0].pressures_bar
    assert p == (0.63, 0.0, 1.26)  # 1 - exp(-1), quantised to 0.01 bar


def test_emulator_refuses_what_the_protocol_forbids():
    emulator = TeensyEmulator(pmax_bar=2.0)
    got = send(emulator, "SET 1.00 2.01 0.00", "SET 1.00 1.00", "SET 1.00 1.000 1.00", "WDT 49",
               "WDT 5000", "FLY", "ID? now")
    assert [r.code for r in got] == [2, 4, 4, 2, None, 3, 4]
    assert got[0].text == "out of range p2=2.01 max=2.00"
    emulator.feed(b"PING*11\n" + b"x" * 100 + b"\n" + b"\r\n")
    assert [r.body for r in replies(emulator)] == ["ERR 1 bad checksum", "ERR 6 line too long"]


# ---- exit paths and faults -------------------------------------------------------------------------
def test_close_vents_and_is_idempotent(served):
    _, emulator = served
    c = connect(served)
    c.set_pressures([1.0, 0.5, 0.2])
    count = emulator.vent_count
    c.close()
    assert emulator.vent_count == count + 1 and emulator.last_vent_reason == "command"
    assert emulator.setpoint_bar == [0.0] * 3
    c.close()
    assert not c.is_open and c.vent() is False


def test_a_corrupted_reply_is_resent_within_the_budget_then_a_protocol_error(client, served):
    """A garbled reply: the same SET goes out again (idempotent), counted; the device executed it
    both times and ends at the setpoint. Past max_retries_per_s in one second the error goes up,
    naming the device and port."""
    _, emulator = served
    emulator.inject("corrupt")
    commands = emulator.commands
    client.set_pressures([0.4, 0.4, 0.4])
    assert emulator.commands == commands + 2 and emulator.setpoint_bar == [0.4, 0.4, 0.4]
    assert client.retries == 1
    emulator.inject("corrupt")
    client.measured()  # a query is resent too
    assert client.retries == 2
    time.sleep(1.05)  # a fresh second: the full budget (3) again
    emulator.inject("corrupt", n=4)
    with pytest.raises(ProtocolError, match="bad checksum") as err:
        client.measured()
    assert f"teensy on {served[0].path}" in str(err.value) and "retry budget of 3/s" in str(err.value)
    assert client.retries == 5  # 2 before, 3 more: the fourth garbled reply in a second is an error


def test_a_watchdog_refusal_is_never_resent(client, served):
    _, emulator = served
    client.set_pressures([0.3, 0.3, 0.3])
    emulator._last_command -= 10.0  # as if the host had been silent for 10 s
    emulator.tick()
    commands = emulator.commands
    with pytest.raises(WatchdogVented):
        client.set_pressures([0.3, 0.3, 0.3])
    assert emulator.commands == commands + 1 and client.retries == 0


def test_a_device_error_reply_carries_the_device_text(client, served):
    served[1].inject("error")
    with pytest.raises(ProtocolError, match="ERR 7 injected fault"):
        client.set_pressures([0.4, 0.4, 0.4])


def test_a_stalled_device_is_retried_then_a_timeout(client, served):
    served[1].inject("stall")  # one lost reply: resent, answered
    client.measured()
    assert client.retries == 1
    time.sleep(1.05)
    served[1].inject("stall", n=10)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="retry budget of 3/s"):
        client.measured()
    # the first try and three retries, each one timeout long
    assert 0.9 * 4 * client.timeout_s <= time.monotonic() - t0 < 4 * client.timeout_s + 3.0
    served[1].clear_faults()
    time.sleep(1.05)
    client.ping()  # the link recovers once the device answers again


def test_a_vanished_port_is_device_lost_and_vent_still_does_not_raise(client, served):
    server, _ = served
    server.close()
    with pytest.raises(DeviceLost):
        client.measured()
    assert client.vent() is False
    client.close()
    assert not client.is_open


def test_a_missing_port_is_device_lost():
    with pytest.raises(DeviceLost, match="cannot open"):
        TeensyClient("/dev/does-not-exist-teensy", [1.0] * 3).open()


# ---- fuzzing ----------------------------------------------------------------------------------------
VALID_REPLIES = ["OK", "ID softcli-teensy 1.0.0 groups=3 pmax_bar=2.00", "P 1.19 0.50 -0.01 t=48213",
                 "ERR 2 out of range p2=2.50 max=2.00", "ERR 5 watchdog vented"]


def parse_as_client(line: bytes) -> None:
    """What the client does with a reply line: parse it, then check it against each request."""
    reply = parse_reply(line)
    for kind in ("OK", "ID", "P"):
        try:
            expect(reply, kind, "?")
        except ProtocolError:
            pass


@given(st.binary(max_size=80))
@FUZZ
def test_random_reply_lines_raise_only_protocol_errors(data):
    try:
        parse_as_client(data + b"\n")
    except ProtocolError:
        pass


@st.composite
def mutated_replies(draw):
    """A valid reply with bytes replaced, inserted or deleted; often re-checksummed so that
    the parser behind the checksum is exercised too."""
    body = bytearray(draw(st.sampled_from(VALID_REPLIES)).encode())
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(body)))
        op = draw(st.sampled_from(["replace", "insert", "delete"]))
        byte = draw(st.sampled_from(b" .-=*0123456789ABCDEFPKOIRzx\x00\xff"))
        if op == "insert" or not body:
            body.insert(i, byte)
        elif op == "replace":
            body[min(i, len(body) - 1)] = byte
        else:
            del body[min(i, len(body) - 1)]
    if draw(st.booleans()):
        return bytes(body) + b"*%02X\n" % checksum(bytes(body))
    return bytes(body) + b"*00\n"


@given(mutated_replies())
@FUZZ
def test_mutated_reply_lines_raise_only_protocol_errors(line):
    try:
        parse_as_client(line)
    except ProtocolError:
        pass


WORDS = ["SET", "GET?", "VENT", "WDT", "PING", "ID?", "set", "FLY", ""]
ARGS = st.one_of(st.sampled_from(["1.00", "2.01", "-0.5", "1e3", "nan", "50", "99999", "0.001", "", "+1"]),
                 st.text(alphabet="0123456789.-", max_size=6))


@st.composite
def command_lines(draw):
    """One LF-terminated line: raw bytes, or a correctly framed body of command-like words."""
    if draw(st.booleans()):
        return draw(st.binary(max_size=90)).replace(b"\n", b"") + b"\n"
    return frame(" ".join([draw(st.sampled_from(WORDS))] + draw(st.lists(ARGS, max_size=5))))


@given(st.lists(command_lines(), min_size=1, max_size=8))
@FUZZ
def test_random_command_lines_never_crash_the_emulator_and_each_gets_one_reply(lines):
    clock = FakeClock()
    emulator = TeensyEmulator(clock=clock)
    for line in lines:
        emulator.feed(line)
        clock.now += 0.01
    got = replies(emulator)  # every reply is itself a valid, checksummed line
    assert len(got) == sum(line not in (b"\n", b"\r\n") for line in lines)
    assert all(r.kind in ("OK", "ID", "P", "ERR") for r in got)


def test_errors_are_hardware_errors_with_exit_code_4():
    for cls in (ProtocolError, DeviceTimeout, DeviceLost, WatchdogVented, GarbledLine):
        assert issubclass(cls, HardwareError) and cls.exit_code == 4


# ---- SETR (firmware 1.1.0) and the old firmware ---------------------------------------------------
def test_setr_sets_and_reads_in_one_exchange(served):
    _, emulator = served
    client = connect(served, watchdog_ms=5000)  # the 0.4 s pause below must not race the watchdog on a busy machine
    commands = emulator.commands
    sent, measured = client.set_and_read([0.8, 0.4, 0.0])
    assert emulator.commands == commands + 1 and emulator.setpoint_bar == [0.8, 0.4, 0.0]
    assert sent.tolist() == [0.8, 0.4, 0.0] and measured.shape == (3,)
    time.sleep(0.4)  # the 50 ms regulator lag has settled
    _, measured = client.set_and_read([0.8, 0.4, 0.0])
    assert np.allclose(measured, [0.8, 0.4, 0.0], atol=0.011)
    assert client.stats["SETR"] == 2 and client.stats["GET?"] == 0
    client.close()


def test_setr_refuses_like_set():
    """The latch, the argument form and the range are checked as for SET (docs: same order)."""
    emulator = TeensyEmulator(clock=FakeClock())
    got = send(emulator, "SETR 1.00 2.01 0.00", "SETR 1.00", "SETR 0.50 0.50 0.50")
    assert [r.code for r in got[:2]] == [2, 4] and got[2].kind == "P"
    assert emulator.setpoint_bar == [0.5, 0.5, 0.5] and emulator.armed


def test_old_firmware_gets_set_then_get_and_no_setr():
    assert send(TeensyEmulator(firmware="1.0.0"), "SETR 0.10 0.10 0.10")[0].code == 3  # unknown to 1.0.0
    server, emulator = serve_teensy(firmware="1.0.0")
    try:
        with TeensyClient(server.path, [2.0] * 3) as c:
            assert c.info.firmware == "1.0.0" and "sn" not in c.info.extra and not c.use_setr
            commands = emulator.commands
            sent, measured = c.set_and_read([0.5, 0.0, 0.0])
            assert emulator.commands == commands + 2 and emulator.setpoint_bar == [0.5, 0.0, 0.0]
            assert c.stats["SET"] == 1 and c.stats["GET?"] == 1 and measured.shape == (3,)
    finally:
        server.close()


def test_id_reply_with_a_serial_number_fits_the_line():
    for groups, pmax in ((3, 2.0), (16, 99.99)):
        emulator = TeensyEmulator(groups=groups, pmax_bar=pmax, serial_number=0xFFFFFFFF)
        line = frame(emulator._cmd_id([]))
        assert len(line) - 1 <= 64
        assert parse_reply(line).info.extra == {"sn": "FFFFFFFF"}


def test_the_emulator_keeps_no_per_command_state():
    """Its memory stays flat: 6600 commands and 1100 vents later nothing has grown with them."""
    import tracemalloc

    emulator = TeensyEmulator(clock=FakeClock())
    send(emulator, "SET 0.50 0.00 0.00", "GET?", "VENT")
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for k in range(1100):
        for c in ("SETR 0.50 0.10 0.00", "GET?", "PING", "SET 0.40 0.10 0.00", "SETR 0.20 0.00 0.00", "VENT"):
            emulator.feed(frame(c))
        emulator.outbox.clear()
    grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(before, "filename")
                if "teensy" in s.traceback[0].filename)
    tracemalloc.stop()
    assert emulator.vent_count >= 1100 and len(emulator.vent_reasons) <= 1000
    assert grown < 100_000
