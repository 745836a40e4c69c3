"""The operator's page in a real browser: ``hil hmi`` in its own process beside a real bridge
(on the S7 emulator over Modbus/TCP, or the in-process station on the wall clock, ``sim-rt``),
the page opened in headless Chromium.
What the page shows is checked against what the station publishes (a Zenoh subscriber of the
test's own) and against the bridge's journal."""

import re
import signal
import time
from pathlib import Path

import pytest

from integration.browser import browser  # noqa: F401  (the fixture)
from integration.hmi_helpers import (
    NO_TUTOR,
    SIMULATED,
    bridge,
    hmi,
    open_page,
    shown_position,
    shown_sample,
    wait_js,
)
from integration.procs import (
    MARGIN_S,
    Events,
    read_journal,
    start_router,
    telemetry_endpoint,
    users_file,
    wait_until,
)

REPO = Path(__file__).resolve().parents[2]
SCREENSHOT = REPO / "out" / "hmi" / "hmi.png"
X_LENGTH_MM = 700.0
CYCLE_S = 0.010
STALE_S = 3.0
"""The most the page may lag the station, beside busy processes (a headless Chromium and the
HMI's loop share two cores with them)."""


def test_the_page_follows_the_run_and_its_stop_ends_it(tmp_path, procs, browser):  # noqa: F811
    router, endpoint = start_router()  # the page is open before the run starts
    procs.append(router)
    server, url = hmi(endpoint)
    procs.append(server)
    page = open_page(browser, url)
    watcher = Events(endpoint, "gantry1")
    procs.append(watcher)
    run = bridge(tmp_path, *SIMULATED, "--connect", endpoint)
    procs.append(run)

    phases: list[str] = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and "IMITATE" not in phases:
        phase = page.text_content("#phase")
        if phase and phase != "-" and (not phases or phases[-1] != phase):
            phases.append(phase)
        time.sleep(0.02)
    assert phases[-1] == "IMITATE" and len(phases) >= 3, phases  # it changes on the page
    assert "imitating" in page.text_content("#guide")

    # the page shows a state sample the station published, exactly (as the page rounds it),
    # and follows the station: the sample it shows advances and is at most STALE_S behind the
    # station's newest (measured in samples, so a busy host's delay to this test's own
    # subscriber does not count against the page), within a second in the median
    rate = 50  # telemetry.rate_hz of the profile
    lags, seqs = [], []
    for _ in range(25):
        time.sleep(0.12)
        shown = shown_sample(page)
        published = {m["seq"]: m["position_mm"] for m in watcher.of("state")}
        assert shown is not None and shown[0] in published, (shown, max(published))
        seq, x, y = shown
        at = published[seq]
        # the page prints one decimal (toFixed(1)): within half of it of the sample's
        assert abs(x - at["x"]) <= 0.05 + 1e-9 and abs(y - at["y"]) <= 0.05 + 1e-9, (shown, at)
        lags.append(max(published) - seq)
        seqs.append(seq)
    assert len(set(seqs)) >= 20, seqs  # it follows the run
    assert max(lags) <= STALE_S * rate and sorted(lags)[len(lags) // 2] <= rate, lags
    SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOT), full_page=True)
    assert SCREENSHOT.stat().st_size > 10_000

    # what a page (or anything speaking to /ws) may send that is no command: named, refused
    for sent, why in (("ws.send('{not json')", "not a command message"),
                      ("send('jog z+')", "expected jog x+, x-, y+, y- or off"),
                      ("send('target x=9000')", "outside 0..700 mm")):
        page.evaluate(f"document.getElementById('reply').textContent = ''; {sent}")
        wait_js(page, "document.getElementById('reply').textContent !== ''", 5)
        assert why in page.text_content("#reply"), sent
    assert server.popen.poll() is None and run.popen.poll() is None

    page.click("#stop")
    assert run.wait(MARGIN_S) == 1  # stopped before the imitation finished
    assert any("stopped by the operator" in line for line in run.lines)
    _, records = read_journal(tmp_path / "run" / "journal.jsonl")
    stops = [r for r in records if "stop" in r["cmd"]]
    assert len(stops) == 1 and stops[0]["by"] == ["anyone"]
    page.close()


def journal_jogs(path):
    """(record, previous record) of every cycle that took a jog off."""
    _, records = read_journal(path)
    return [(r, records[i - 1]) for i, r in enumerate(records) if "jog off" in r["cmd"]]


def test_a_stroke_demonstrated_from_the_page_is_learned_and_the_dead_man_holds(
        tmp_path, procs, browser):  # noqa: F811
    # the S7 emulator, its tutor off the joystick; a device outage of a busy host rides
    # through (valves safe meanwhile) instead of faulting the process: this test is the jog's
    run = bridge(tmp_path, *NO_TUTOR, "--set", "lfd.jog_timeout_ms=300", "--set",
                 "cycle.io_fault_after_ms=5000", timeout="150", station=[])
    procs.append(run)
    endpoint = telemetry_endpoint(run)
    watcher = Events(endpoint, "gantry1")
    procs.append(watcher)
    server, url = hmi(endpoint)
    procs.append(server)
    page = open_page(browser, url)
    wait_js(page, "document.getElementById('phase').textContent === 'DEMO_X'", 90)
    assert "demonstrate X" in page.text_content("#guide")
    assert re.fullmatch(r"stroke 1 of about \d+", page.text_content("#progress"))

    # hold X+ until the carriage is near the end, let go: the stroke is learned
    page.hover("#jog-x-plus")
    page.mouse.down()
    wait_until(lambda: (shown_position(page) or (0, 0))[0] > 600, 30, "the carriage at 600 mm")
    page.mouse.up()
    learned = watcher.wait_event(r"^x stroke 1: ", 20)
    mm, pattern = map(float, re.match(r"x stroke 1: ([\d.]+) mm -> pattern ([\d.]+)",
                                      learned["text"]).groups())
    assert pattern == pytest.approx(min(1.0, mm / X_LENGTH_MM), abs=2e-4)
    assert mm > 620  # the carriage coasted on after the valve closed, as from the joystick
    settled = watcher.of("state")[-1]["position_mm"]["x"]
    assert settled == pytest.approx(mm, abs=3.0)
    wait_js(page, "document.getElementById('progress').textContent.includes('stroke 1')"
                           " && document.getElementById('guide').textContent.includes('back')", 5)

    # the page loses focus while X- is held: the jog ends
    since = watcher.count()
    page.hover("#jog-x-minus")
    page.mouse.down()
    watcher.wait_event(r"^jog x-: the HMI drives x", 5, since)
    page.evaluate("window.dispatchEvent(new Event('blur'))")
    watcher.wait_event(r"^jog x- ended: released", 5, since)
    page.mouse.up()

    # the page goes away while X- is held: the HMI lets go for it
    since = watcher.count()
    page.hover("#jog-x-minus")
    page.mouse.down()
    watcher.wait_event(r"^jog x-: the HMI drives x", 5, since)
    page.close()
    watcher.wait_event(r"^jog x- ended: released", 5, since)

    # the HMI dies while X- is held (no jog off from anyone): the bridge's dead-man ends it
    since = watcher.count()
    page = open_page(browser, url)
    events = [m["text"] for m in watcher.of("event")[-8:]]
    wait_until(lambda: page.text_content("#phase") == "DEMO_X", 15,
               f"DEMO_X on the new page (events: {events})")
    page.hover("#jog-x-minus")
    page.mouse.down()
    watcher.wait_event(r"^jog x-: the HMI drives x", 5, since)
    server.popen.send_signal(signal.SIGKILL)
    ended = watcher.wait_event(r"^jog x- ended: no refresh within 30 cycles", 5, since)
    page.close()

    watcher.put("hil/gantry1/command", "stop")
    assert run.wait(MARGIN_S) == 1
    jogs = journal_jogs(tmp_path / "run" / "journal.jsonl")
    assert len(jogs) >= 3  # the release after the stroke, the blur, the closed page
    for record, before in jogs:
        if not before["in"]["ok"]:
            continue  # a busy host made the cycle before a device fault: valves safe anyway
        driving = [k for k in ("x_extend", "x_retract") if before["out"]["bits"][k]]
        assert driving, f"seq {before['seq']}: nothing driven before the jog off"
        assert not any(record["out"]["bits"][k] for k in driving), \
            f"seq {record['seq']}: the valve still driven in the cycle that took jog off"
    _, records = read_journal(tmp_path / "run" / "journal.jsonl")
    end = ended["slot"]
    last_jog = max(r["slot"] for r in records if r["slot"] < end
                   and any(c.startswith("jog x-") for c in r["cmd"]))
    between = [r for r in records if last_jog <= r["slot"] < end]
    # driven through the 30 slots (300 ms) after the last refresh, stopped in the next one
    assert all(r["slot"] <= last_jog + 30 for r in between) and end > last_jog + 30
    assert all(r["out"]["bits"]["x_retract"] for r in between if r["in"]["ok"])
    assert not next(r for r in records if r["slot"] == end)["out"]["bits"]["x_retract"]



def credentials(tmp_path, user):
    """The plant's profile (its users and operators) with this user's password."""
    password = tmp_path / f"{user}.password"
    password.write_text(f"{user}-secret\n")
    return ["--profile", "gantry-emulated", "--set", f'telemetry.auth.user="{user}"',
            "--set", f'telemetry.auth.password_file="{password}"',
            "--set", f'telemetry.auth.users_file="{tmp_path / "users.txt"}"',
            "--set", 'telemetry.auth.operators=["op"]']


def test_a_viewer_sees_the_buttons_disabled_and_an_operator_commands_as_itself(
        tmp_path, procs, browser):  # noqa: F811
    users = users_file(tmp_path)
    run = bridge(tmp_path, "--listen", "tcp/127.0.0.1:0",
                 "--set", f'telemetry.auth.users_file="{users}"',
                 "--set", 'telemetry.auth.operators=["op"]')
    procs.append(run)
    endpoint = telemetry_endpoint(run)
    viewer, viewer_url = hmi(endpoint, *credentials(tmp_path, "view"))
    procs.append(viewer)
    page = open_page(browser, viewer_url)
    wait_js(page, "document.getElementById('phase').textContent !== '-'", 30)
    for button in ("#stop", "#resume", "#jog-x-plus", "#send-target"):
        assert page.is_disabled(button), button
    assert "view is a viewer" in page.text_content("#user")
    page.evaluate("send('stop')")  # past the disabled button: the server refuses it too
    wait_js(page, "document.getElementById('reply').textContent.includes('refused')", 5)
    assert "may not command" in page.text_content("#reply")
    assert run.popen.poll() is None

    operator, operator_url = hmi(endpoint, *credentials(tmp_path, "op"))
    procs.append(operator)
    op_page = open_page(browser, operator_url)
    wait_js(op_page, "document.getElementById('phase').textContent !== '-'", 30)
    assert not op_page.is_disabled("#stop")
    op_page.click("#stop")
    assert run.wait(MARGIN_S) == 1  # stopped before the imitation finished
    _, records = read_journal(tmp_path / "run" / "journal.jsonl")
    stops = [r for r in records if "stop" in r["cmd"]]
    assert len(stops) == 1 and stops[0]["by"] == ["op"]
    page.close()
    op_page.close()
