"""``hil router``: a Zenoh router of the project's own, for bridges and watchers to meet at.

It listens on ``--listen`` endpoints (default ``tcp/127.0.0.1:0``, the port from the OS),
links to other routers given with ``--connect``, has multicast scouting off, and prints
``router on ENDPOINT`` for each endpoint it really listens on. It runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import threading

from hil.errors import UserError
from hil.telemetry import listening_locators, open_session, session_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                        help="endpoint to listen on (default tcp/127.0.0.1:0; repeatable)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="another router to link to (repeatable)")


def run(args: argparse.Namespace) -> int:
    listen = args.listen or ["tcp/127.0.0.1:0"]
    for e in [*listen, *args.connect]:
        if "/" not in e:
            raise UserError(f"endpoint {e!r}: expected PROTOCOL/ADDRESS:PORT")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    session = open_session(session_config("router", listen, args.connect),
                           f"router on {', '.join(listen)}")
    try:
        for locator in listening_locators(session, "router"):
            print(f"router on {locator}", flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        session.close()
    return 0
