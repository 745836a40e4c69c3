"""Positioning helpers: the valve law and the standstill tracker."""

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
