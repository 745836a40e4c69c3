"""``hil bench cycle --device s7`` where it does not depend on timing: the bare python-snap7
client and the driver count a reply later than the production timeout as a fault and never as
good time, and the requests a cycle are the server's count less the two readings of it."""

import threading

import pytest
from hil_tools.bench import cycle, s7comm
from snap7 import SrvArea

from hil.config import profile
from hil.errors import UserError


def stall_during(server, seconds):
    """The data block locked for ``seconds`` from now (a PLC that answers late)."""
    server.lock_area(SrvArea.DB, 1)
    timer = threading.Timer(seconds, server.unlock_area, (SrvArea.DB, 1))
    timer.start()
    return timer


@pytest.mark.parametrize("client", ["driver", "snap7"])
def test_a_reply_later_than_the_production_timeout_is_a_fault_not_good_time(server, client):
    from hil_devices.s7comm import open_s7

    port = server.server_socket.getsockname()[1]
    # a 100 ms period: the driver's read waits 80 ms (the I/O budget) for its reply
    device = open_s7(profile.load(s7comm.PROFILE, [f"s7.port={port}", "cycle.period_ms=100"])
                     ).device
    device.configure()
    device.activate()
    io = cycle.DriverIo(device) if client == "driver" else \
        s7comm.Snap7Io(port, device.timeout_s, device)
    try:
        assert io.cycle() == cycle.GOOD
        timer = stall_during(server, 0.3)
        assert io.cycle() == cycle.LATE
        timer.join()
        outcomes = [io.cycle() for _ in range(3)]
        assert outcomes[-1] == cycle.GOOD, outcomes
    finally:
        io.close()
        device.shutdown()


def test_the_requests_a_cycle_leave_out_the_two_readings_of_the_counter():
    counts = iter([100, 100 + 2 * 50 + 1])  # the second reading counted before it is answered

    class Cycling(cycle.IoClient):
        def cycle(self):
            return cycle.GOOD

    assert s7comm.requests_per_cycle(Cycling(), lambda: next(counts), 50) == 2.0
    wrapped = iter([65530, (65530 + 5 * 4 + 1) % 65536])  # the 16-bit word wraps
    assert s7comm.requests_per_cycle(Cycling(), lambda: next(wrapped), 4) == 5.0


def test_device_is_a_cycle_option_only():
    import argparse

    from hil_tools import bench

    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    with pytest.raises(UserError, match="--device: only hil bench cycle takes a device"):
        bench.run(parser.parse_args(["cells", "--device", "s7"]))
    args = parser.parse_args(["cycle", "--device", "s7"])
    assert set(cycle.targets_for(args)) == {"io_ratio_vs_raw", "round_trips_per_cycle"}
    assert cycle.targets_for(parser.parse_args(["cycle"])) is cycle.TARGETS
