"""Telemetry into an existing Zenoh router: ``--connect`` and ``--station``."""

import json
import subprocess
import threading

import zenoh

from hil.telemetry import listening_locators, session_config
from integration.procs import HIL


def test_run_publishes_to_an_existing_router(tmp_path):
    router = zenoh.open(session_config("router", ["tcp/127.0.0.1:0"], []))
    received = []
    lock = threading.Lock()

    def on_sample(sample):
        with lock:
            received.append((str(sample.key_expr), json.loads(sample.payload.to_string())))

    try:
        endpoint = listening_locators(router, "router")[0]
        sub = router.declare_subscriber("hil/bench-7/**", on_sample)
        r = subprocess.run([*HIL, "run", "--virtual", "--no-plots", "--quiet",
                            "--set", 'lfd.demonstration="simulation"', "--station", "bench-7",
                            "--connect", endpoint, "--out", str(tmp_path)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr
        sub.undeclare()
    finally:
        router.close()
    keys = {k for k, _ in received}
    assert {"hil/bench-7/event", "hil/bench-7/state", "hil/bench-7/summary"} <= keys
    summary = next(m for k, m in received if k.endswith("/summary"))
    assert summary["phase"] == "DONE"
