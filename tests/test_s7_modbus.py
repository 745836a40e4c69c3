"""The S7 driver against a PLC that misbehaves on purpose (tests/modbus_fakes.py): it never
raises out of a cycle, names every fault, closes a half-open connection after a bounded number
of timeouts, backs off without hammering, applies the exception-code policy, and leaves the
outputs in the station contract's safe state with the magnet as it was."""

import struct
import time

import pytest
from hil_devices.modbus.device import MAX_IN_FLIGHT, S7ModbusDevice
from modbus_fakes import CLOSE, exception_reply, good_reply
from tables import io, modbus

from hil.config import profile
from hil.station.connected import MAX_TIMEOUTS
from hil.station.contract import FORCED_OFF, MAGNET
from hil.station.device import DeviceConfigurationError
from hil.station.image import OutputImage

PIPELINED = "modbus.pipeline=true"
PERIOD_S = 0.05  # a slow cycle: the fake server is a thread that the host may delay
ANSWERED = ("cycle.period_ms=1000", "cycle.max_cycle_ms=1000", "modbus.io_budget_ms=900",
            "modbus.timeout_ms=400", "plc.watchdog_ms=2000")
"""For tests where every request is answered: timeouts far above a host stall (10-90 ms), so
none can fault a read; the 20 ms of ``device_for`` stay for the tests about timeouts."""
BUSY = ("cycle.period_ms=1000", "cycle.max_cycle_ms=1000", "modbus.io_budget_ms=900",
        "modbus.timeout_ms=100", "plc.watchdog_ms=2000")
"""As ANSWERED, for the busy tests: a retry is asked while a timeout still fits in the 450 ms
a call has, so these leave 350 ms for retries."""


def device_for(server, *extra, give_up_s=0.0):
    p = profile.load(overrides=[f"modbus.port={server.port}", "cycle.period_ms=50",
                                "modbus.timeout_ms=20", "modbus.io_budget_ms=45",
                                "modbus.reconnect_delay_ms=20",
                                "modbus.reconnect_delay_max_ms=160", "modbus.pipeline=false",
                                *extra])
    d = S7ModbusDevice(modbus(p), io(p), p.axes, p.cycle.period_s, give_up_s)
    d.configure()
    return d, p


def cycles(device, seconds, outputs=None):
    """Read and write like the loop does for ``seconds``; the images read."""
    images = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:  # bounded by the time
        images.append(device.read())
        if outputs is not None:
            device.write(outputs)
        time.sleep(PERIOD_S)
    return images


def cycles_until(device, within_s, done):
    """Cycle until ``done(image)`` holds for a read or ``within_s`` passes; the images read."""
    images = []
    end = time.monotonic() + within_s
    while time.monotonic() < end and not (images and done(images[-1])):  # bounded by the time
        images.append(device.read())
        time.sleep(PERIOD_S)
    return images


def cycles_until_ok(device, within_s):
    """Cycle until a read succeeds or ``within_s`` passes; the images read."""
    return cycles_until(device, within_s, lambda image: image.ok)


OUT = OutputImage({"x_extend": True, "magnet": True, "x_retract": False, "y_extend": False,
                   "y_retract": False, "z_down": False}, {"heartbeat": 1, "lfd_phase": 3})


def coil_writes(server):
    """(address, [bits]) of every FC15 the server got."""
    result = []
    for r in server.requests:
        if r.function == 15:
            address, count, nbytes = struct.unpack_from(">HHB", r.pdu, 1)
            packed = r.pdu[6:6 + nbytes]
            result.append((address, [bool(packed[i // 8] >> (i % 8) & 1) for i in range(count)]))
    return result


def test_a_good_plc_gives_the_image_and_takes_the_outputs(plc):
    server = plc(lambda req: [good_reply(req, bits={8: True}, registers={0: 1234})])
    d, _p = device_for(server, *ANSWERED)
    d.activate()
    image = d.read()
    assert image.ok and image.bits["x_at_min"] and image.positions["x"].raw == 1234
    d.write(OUT)
    assert coil_writes(server)[-1] == (0, [True, False, False, False, False, True])
    d.shutdown()


def test_half_open_plc_is_left_after_a_bounded_number_of_timeouts(plc):
    server = plc(lambda req: [])  # accepts, never answers
    d, _ = device_for(server)
    d.activate()
    images = cycles(d, 2.0, OUT)
    assert not any(i.ok for i in images)
    # the check of the map at each connect times out, and is asked again the next cycles on
    # that connection; it is closed after MAX_TIMEOUTS in a row (give_up_s 0 here), the first
    # of them the activation's
    faults = [i.fault for i in images]
    assert "no reply within 20 ms" in faults[0] and "reconnect in" not in faults[0]
    closed = f"({MAX_TIMEOUTS} timeouts in a row): connection closed"
    first_close = next(n for n, f in enumerate(faults) if closed in f)
    assert first_close == MAX_TIMEOUTS - 2, faults[:first_close + 1]
    assert all("reconnect in" not in f for f in faults[:first_close])
    assert not any(r.function not in (1, 2, 3, 4) for r in server.requests)  # nothing written
    # reconnected again and again, each gap the connection's checks (their timeouts and the
    # cycles between) and a backoff delay growing to the cap (20, 40, 80, 160 ms): the gaps
    # grow by 140 ms (100 allowed, for the host's delays of the cycles)
    assert server.connections >= 4
    gaps = [b - a for a, b in zip(server.connected_at, server.connected_at[1:], strict=False)]
    assert max(gaps) - min(gaps) > 0.1, gaps
    d.shutdown()


@pytest.mark.parametrize("pipelined", [False, True])
def test_a_check_answered_late_keeps_its_connection_and_is_asked_again(plc, pipelined):
    """A station process that accepts the connection and answers its first request 60 ms late
    (3x the timeout: waiting for the CPU of a busy host): the check times out, the connection
    is kept, and the next cycle's check passes on it; no backoff, no new connection, nothing
    written before the check passed. Closed on the timeout (as it once was), the connection
    waited out a backoff delay, and the checks of the next ones timed out as well."""
    state = {"late_s": 0.06}

    def script(req):
        if state["late_s"]:
            time.sleep(state["late_s"])
            state["late_s"] = 0.0
        return [good_reply(req, registers={0: 55})]

    server = plc(script)
    d, _ = device_for(server, *([PIPELINED] if pipelined else []))
    d.activate()
    assert not d.checked and "no reply within 20 ms" in (d.fault or "")
    d.write(OUT)  # unchecked: not written
    assert not any(r.function in (15, 16) for r in server.requests)
    time.sleep(PERIOD_S)
    checking = d.read()
    assert not checking.ok and checking.fault == f"connected to {d.where} again"
    assert d.checked
    image = d.read()
    assert image.ok and image.positions["x"].raw == 55
    d.write(OUT)
    assert server.connections == 1
    assert d.backoff.failures == 0
    d.shutdown()


def test_a_plc_that_falls_silent_is_left_after_max_timeouts(plc):
    state = {"silent": False}
    server = plc(lambda req: [] if state["silent"] else [good_reply(req)])
    d, _ = device_for(server)
    d.activate()
    # answered until a good read (a probe or read the host delayed past 20 ms is tried again
    # on a later connection); then nothing more
    images = cycles_until_ok(d, within_s=5.0)
    assert images[-1].ok, [i.fault for i in images]
    state["silent"] = True
    connected = server.connections
    closed = f"({MAX_TIMEOUTS} timeouts in a row): connection closed"
    images = cycles_until(d, 5.0, lambda image: closed in (image.fault or ""))
    assert closed in images[-1].fault, [i.fault for i in images]
    assert len(images) == MAX_TIMEOUTS  # one timed-out read a cycle, each on that connection
    # and a new connection is tried (its check of the map times out too)
    cycles_until(d, 5.0, lambda image: server.connections > connected)
    assert server.connections > connected
    d.shutdown()


def test_a_plc_silent_for_less_than_give_up_keeps_its_connection_and_is_read_again(plc):
    state = {"silent": False}
    server = plc(lambda req: [] if state["silent"] else [good_reply(req, registers={0: 77})])
    d, _ = device_for(server, give_up_s=0.6)
    d.activate()
    assert cycles_until_ok(d, within_s=5.0)[-1].ok
    connected = server.connections
    state["silent"] = True
    silent = cycles(d, 0.3)  # several timeouts in a row, more than MAX_TIMEOUTS
    assert len(silent) > MAX_TIMEOUTS and not any(i.ok for i in silent)
    assert all("connection closed" not in i.fault for i in silent), [i.fault for i in silent]
    state["silent"] = False
    back = cycles_until_ok(d, within_s=5.0)
    assert back[-1].ok and back[-1].positions["x"].raw == 77
    assert server.connections == connected  # the same connection all along
    d.shutdown()


def test_a_plc_silent_for_give_up_is_left_naming_how_long(plc):
    state = {"silent": False}
    server = plc(lambda req: [] if state["silent"] else [good_reply(req)])
    d, _ = device_for(server, give_up_s=0.3)
    d.activate()
    assert cycles_until_ok(d, within_s=5.0)[-1].ok
    state["silent"] = True
    started = time.monotonic()
    images = cycles_until(d, 5.0, lambda image: "connection closed" in (image.fault or ""))
    closed_after = time.monotonic() - started
    assert "connection closed" in images[-1].fault, [i.fault for i in images]
    silent_ms = int(images[-1].fault.split("silent for ")[1].split(" ms")[0])
    assert silent_ms >= 300 and closed_after >= 0.3
    d.shutdown()


def test_pipelined_reads_late_for_a_cycle_are_taken_in_the_next_not_asked_again(plc):
    state = {"late_s": 0.0}

    def script(req):
        if req.function == 2 and state["late_s"]:
            time.sleep(state["late_s"])  # this PLC (or its host) answers late, once
            state["late_s"] = 0.0
        return [good_reply(req, registers={0: 4321})]

    server = plc(script)
    d, _ = device_for(server, PIPELINED)
    d.activate()
    assert cycles_until_ok(d, within_s=5.0)[-1].ok
    state["late_s"] = 0.06  # 3x the 20 ms timeout
    asked = len(server.requests)
    late = d.read()
    assert not late.ok and "no reply within 20 ms" in late.fault
    time.sleep(PERIOD_S)
    image = d.read()  # the reply came meanwhile: taken, not asked again
    assert image.ok and image.positions["x"].raw == 4321
    functions = [r.function for r in server.requests[asked:]]
    assert functions == [2, 4, 3], functions  # one batch of reads for both cycles
    assert d.late_reads == 1
    d.shutdown()


def test_late_reads_are_taken_without_waiting_for_the_writes_sent_after_them(plc):
    state = {"late": {}}

    def script(req):
        time.sleep(state["late"].pop(req.function, 0.0))  # late once, where the test says
        return [good_reply(req, registers={0: 555})]

    server = plc(script)
    d, _ = device_for(server, PIPELINED)
    d.activate()
    assert cycles_until_ok(d, within_s=5.0)[-1].ok
    state["late"] = {2: 0.06, 16: 0.2}  # the reads 60 ms late, then the writes after them
    assert not d.read().ok  # 20 ms timeout
    d.write(OUT)  # queued behind the late reads, and late itself
    time.sleep(PERIOD_S)
    image = d.read()  # the reads' replies are in; the write's is not, and is not waited for
    assert image.ok and image.positions["x"].raw == 555, image.fault
    assert d.awaited and {p.function for p in d.awaited} == {15, 16}
    # and a reply taken is an answer: the silence counts from it
    assert time.monotonic() - d.client.answered_at < 0.1
    d.shutdown()


def test_a_silent_plc_is_not_sent_more_than_max_in_flight_requests(plc):
    state = {"silent": False}
    server = plc(lambda req: [] if state["silent"] else [good_reply(req)])
    d, _ = device_for(server, PIPELINED, give_up_s=10.0)
    d.activate()
    assert cycles_until_ok(d, within_s=5.0)[-1].ok
    state["silent"] = True
    asked = len(server.requests)
    images = cycles(d, 1.0, OUT)  # about 20 cycles, each of which would write twice
    assert not any(i.ok for i in images)
    assert len(d.awaited) <= MAX_IN_FLIGHT and d.writes_held > 0
    assert len(server.requests) - asked <= MAX_IN_FLIGHT, len(server.requests) - asked
    d.shutdown()


def test_backoff_grows_against_garbage_and_resets_only_after_a_good_read(plc):
    state = {"garbage": True}

    def script(req):
        return [b"\xff" * 12] if state["garbage"] else [good_reply(req)]

    server = plc(script)
    d, _ = device_for(server)
    d.activate()
    cycles(d, 1.5)
    garbage_connections = server.connections
    # doubling from 20 ms to 160 ms, each attempt also waiting out its timeouts: far from one a
    # cycle (30 in 1.5 s)
    assert 3 <= garbage_connections <= 12, server.connected_at
    assert d.backoff.delay_s == pytest.approx(0.16)
    state["garbage"] = False
    # the next attempt is up to 160 ms away, and one the host delays past a 20 ms timeout
    # fails and waits 160 ms again: the time allowed is many attempts, not one
    images = cycles_until_ok(d, within_s=5.0)
    assert images[-1].ok, [i.fault for i in images]
    assert d.backoff.delay_s == pytest.approx(0.02)  # reset by the good read


def test_a_plc_that_hangs_up_after_every_reply_is_not_hammered(plc):
    server = plc(lambda req: [good_reply(req), CLOSE])
    d, _ = device_for(server)
    d.activate()  # the check of the map meets the hang-up: a fault, not an exception
    images = cycles(d, 1.5)
    assert not any(i.ok for i in images)
    assert any("connection closed by the server" in (i.fault or "") for i in images)
    # no read ever completes, so the delay is never reset: 20, 40, 80, 160, 160 ... ms
    assert server.connections <= 12, server.connected_at
    d.shutdown()


def test_garbage_and_bad_frames_before_good_replies_are_counted_and_ride_through(plc):
    def script(req):
        bad = [b"\x13\x37\x00\x09garbage!"]
        if req.index % 3 == 1:
            other = good_reply(req)
            bad = [other[:6] + bytes([9]) + other[7:]]  # from unit 9
        return [*bad, good_reply(req, registers={0: 777})]

    server = plc(script)
    d, _ = device_for(server, *ANSWERED)  # every request is answered
    d.activate()
    images = cycles(d, 0.5)
    assert all(i.ok for i in images), [i.fault for i in images if not i.ok]
    assert images[-1].positions["x"].raw == 777
    # each reply had its one bad frame before it: 12 bytes of garbage, or a reply from unit 9
    from_unit_9 = sum(r.index % 3 == 1 for r in server.requests)
    assert d.client.rejected == {"garbage bytes": 12 * (len(server.requests) - from_unit_9),
                                 "wrong unit id": from_unit_9}, d.client.rejected
    d.shutdown()


@pytest.mark.parametrize(("area", "function"), [
    ("discrete_inputs", 2), ("input_registers", 4), ("holding_registers", 3), ("coils", 1)])
def test_exception_2_at_the_first_connect_is_a_profile_error_naming_area_and_address(
        plc, area, function):
    mapped = getattr(io(profile.load()), area).values()
    address = f"{min(mapped)}..{max(mapped)}"  # the area as the profile maps it, read at once
    server = plc(lambda req: [exception_reply(req, 2) if req.function == function
                              else good_reply(req)])
    d, _ = device_for(server, *ANSWERED)
    with pytest.raises(DeviceConfigurationError, match=rf"io\.{area} \(addresses {address}\): "
                       r".*exception 2 \(illegal data address\); the profile's map does not "
                       r"fit this PLC"):
        d.activate()


def test_exception_3_later_is_a_device_fault(plc):
    state = {"refuse": False}
    server = plc(lambda req: [exception_reply(req, 3) if state["refuse"] and req.function == 4
                              else good_reply(req)])
    d, _ = device_for(server, *ANSWERED)
    d.activate()
    assert d.read().ok
    state["refuse"] = True
    image = d.read()
    assert not image.ok and "exception 3 (illegal data value)" in image.fault
    d.shutdown()


def test_busy_is_asked_again_within_the_budget(plc):
    def script(req):
        return [exception_reply(req, 6) if req.function == 4 and req.index % 3 else
                good_reply(req)]

    server = plc(script)
    d, _ = device_for(server, *BUSY)  # two retries fit in the 350 ms
    d.activate()
    asked, retried = len(server.requests), d.busy_retries
    image = d.read()
    assert image.ok, image.fault
    busy = [r for r in server.requests[asked:] if r.function == 4 and r.index % 3]
    assert busy and d.busy_retries - retried == len(busy)  # each busy reply asked again


def test_busy_beyond_the_budget_is_a_fault(plc):
    server = plc(lambda req: [exception_reply(req, 6) if req.function == 4 else good_reply(req)])
    d, _ = device_for(server, *BUSY)
    d.activate()
    asked, retried = len(server.requests), d.busy_retries
    t0 = time.monotonic()
    image = d.read()
    assert not image.ok and "exception 6 (server device busy)" in image.fault
    busy = [r for r in server.requests[asked:] if r.function == 4]
    assert len(busy) >= 2 and d.busy_retries - retried == len(busy) - 1  # the last one faults
    assert time.monotonic() - t0 < 1.0  # it gave up (the budget is 450 ms a call)
    assert d.client.connected  # busy is an answer: the connection is fine
    d.shutdown()


@pytest.mark.parametrize(("code", "name"), [(4, "server device failure"),
                                             (11, "gateway target device failed to respond")])
def test_failure_codes_are_device_faults_and_keep_the_connection(plc, code, name):
    state = {"fail": False}
    server = plc(lambda req: [exception_reply(req, code) if state["fail"] else good_reply(req)])
    d, _ = device_for(server, *ANSWERED)
    d.activate()
    state["fail"] = True
    image = d.read()
    assert not image.ok and f"exception {code} ({name})" in image.fault
    assert d.client.connected and server.connections == 1
    d.shutdown()


def test_deactivate_writes_the_safe_state_with_the_magnet_as_it_was(plc):
    server = plc(lambda req: [good_reply(req)])
    d, _ = device_for(server, *ANSWERED)
    d.activate()
    d.read()
    d.write(OUT)  # x moving, workpiece held
    d.deactivate()
    address, bits = coil_writes(server)[-1]
    assert address == 0 and bits == [False, False, False, False, False, True]
    d.shutdown()


def test_a_magnet_never_commanded_is_not_touched_at_deactivate(plc):
    server = plc(lambda req: [good_reply(req)])
    d, p = device_for(server, *ANSWERED)
    d.activate()
    d.deactivate()
    writes = coil_writes(server)
    assert writes == [(0, [False] * len(FORCED_OFF))]
    assert io(p).coils[MAGNET] not in range(0, len(FORCED_OFF))


def test_safe_state_over_a_fresh_connection_when_the_old_one_is_gone(plc):
    server = plc(lambda req: [good_reply(req)])
    d, _ = device_for(server, *ANSWERED)
    d.activate()
    d.write(OUT)
    d.client.close()  # the link dropped just before the stop
    d.shutdown()
    assert coil_writes(server)[-1] == (0, [False, False, False, False, False, True])
    assert d.safe_write_error is None


def test_pipelined_reads_and_writes_keep_their_order_and_give_the_same_image(plc):
    server = plc(lambda req: [good_reply(req, registers={0: 1234, 1: 4321})])
    d, _ = device_for(server, *ANSWERED, PIPELINED)
    d.activate()
    server.requests.clear()
    image = d.read()
    assert image.ok and {a: r.raw for a, r in image.positions.items()} == {"x": 1234, "y": 4321}
    d.write(OutputImage({"x_extend": True, MAGNET: False}, {"heartbeat": 7, "lfd_phase": 2}))
    assert d.awaited  # their replies are taken with the next read
    assert d.read().ok and not d.awaited
    functions = [r.function for r in server.requests]
    assert functions[:4] == [2, 4, 3, 16] and set(functions[4:-3]) == {15}
    assert functions[-3:] == [2, 4, 3]
    tids = [r.tid for r in server.requests]
    assert tids == sorted(tids) and len(set(tids)) == len(tids)
    d.shutdown()


def test_an_exception_inside_a_pipeline_is_named_and_no_reply_is_left_behind(plc):
    state = {"refuse": True}

    def script(req):
        return [exception_reply(req, 4) if req.function == 4 and state["refuse"]
                else good_reply(req)]

    server = plc(script)
    d, _ = device_for(server, *ANSWERED, PIPELINED)
    d.activate()
    image = d.read()
    assert not image.ok and "FC4 address 0 count 2: exception 4" in image.fault
    state["refuse"] = False
    assert d.read().ok
    assert not d.client.rejected  # the FC3 reply after the exception was taken, not skipped
    d.shutdown()


def test_busy_inside_a_pipeline_is_asked_again(plc):
    state = {"busy": 0}

    def script(req):
        if req.function == 4 and state["busy"]:
            state["busy"] -= 1
            return [exception_reply(req, 6)]
        return [good_reply(req)]

    server = plc(script)
    d, _ = device_for(server, *BUSY, PIPELINED)
    d.activate()  # the probe asks one request at a time: not busy, so the retries below are
    state["busy"] = 2  # the pipelined read's
    asked = len(server.requests)
    image = d.read()
    assert image.ok, image.fault
    asked_fc4 = [r for r in server.requests[asked:] if r.function == 4]
    assert state["busy"] == 0 and len(asked_fc4) == 3  # the two busy replies each asked again
    d.shutdown()
