"""Positioning helpers: the valve law and the standstill tracker."""

import itertools

from hil.axis import AxisTracker, valve_command


def test_valve_law_closes_early_by_the_coasting_distance():
    assert valve_command(100.0, 0.0, 0.0, 4.0, 0.06) == 1
    assert valve_command(100.0, 98.0, 0.0, 4.0, 0.06) == 0  # inside the band
    # 50 mm short at 650 mm/s: coasting 39 mm leaves 11 mm, more than half the band: drive
    assert valve_command(100.0, 50.0, 650.0, 4.0, 0.06) == 1
    # 30 mm short at 650 mm/s: it would coast past: close now
    assert valve_command(100.0, 70.0, 650.0, 4.0, 0.06) == 0
    assert valve_command(0.0, 100.0, 0.0, 4.0, 0.06) == -1


def test_tracker_speed_and_standstill():
    t = AxisTracker(period_s=0.01, settle_cycles=5)
    for k in range(5):
        t.update(10.0 * k)  # 10 mm per 10 ms
    assert abs(t.speed - 1000.0) < 1e-9 and not t.settled
    for _ in range(5):
        t.update(40.5)
    assert t.settled and t.speed == 0.0


def test_a_standing_axis_at_the_band_edge_gives_a_steady_command():
    """Readings scattered around the band's edge (0.3 mm noise, 1 sigma) must not switch the
    valve on and off from cycle to cycle: judged by the settle window's mean, the command
    of a standing axis stays the same (a mean on the edge is held by the hysteresis)."""
    import random

    rng = random.Random(4)
    band, target = 4.0, 100.0
    t = AxisTracker(period_s=0.01, settle_cycles=15)
    for edge in (target + band - 0.1, target + band + 0.1, target - band - 0.1):
        t.reset()
        raw_commands, commands = [], []
        command = 0
        for _ in range(200):
            reading = edge + rng.gauss(0.0, 0.3)
            t.update(reading)
            if t.settled:
                raw_commands.append(valve_command(target, reading, 0.0, band, 0.06))
                command = valve_command(target, t.position, t.speed, band, 0.06,
                                        holding=command == 0, hysteresis_mm=0.5)
                commands.append(command)
        raw_changes = sum(a != b for a, b in itertools.pairwise(raw_commands))
        changes = sum(a != b for a, b in itertools.pairwise(commands))
        assert raw_changes > 20  # the noise alone flips a raw-reading command
        assert changes <= 2, (edge, commands)


def test_the_position_of_a_moving_axis_is_its_last_reading():
    t = AxisTracker(period_s=0.01, settle_cycles=5)
    for k in range(6):
        t.update(10.0 * k)
    assert t.position == 50.0
