"""``hil send``: one operator command to a station, over the Zenoh network.

``hil send --connect E --station S stop`` puts ``stop`` on ``hil/S/command``; with
``--profile`` naming this operator (``telemetry.auth.user``, its password file or variable)
it authenticates and puts on ``hil/S/command/<user>``, the key only that operator may put on,
so the bridge journals who sent it (``hil.access``). The command is checked here as the
bridge will check it (``hil.commands``), so a typo is named at once; whether the station
accepted it shows in its events (``hil watch``).
"""

from __future__ import annotations

import argparse
import json
import time

from hil import access
from hil import profile as profile_mod
from hil.commands import CommandError, parse
from hil.errors import UserError
from hil.watch_cmd import add_credentials, client_session

ROUTED_WAIT_S = 2.0
"""How long to wait for a router to be linked before putting (a put with none is lost)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", action="append", required=True, metavar="ENDPOINT",
                        help="router endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    parser.add_argument("--station", required=True, help="the station's name")
    parser.add_argument("words", nargs="+", metavar="COMMAND",
                        help="resume, stop, target x=MM or target y=MM")
    add_credentials(parser)


def run(args: argparse.Namespace) -> int:
    text = " ".join(args.words)
    user = None
    if args.profile:
        profile = profile_mod.load(profile_mod.find(args.profile), [*args.set])
        user = profile.telemetry.auth.user
        lengths = profile.axes
    else:
        lengths = profile_mod.load(profile_mod.DEFAULT_PROFILE).axes
    try:
        parse(text, lengths)
    except CommandError as exc:
        raise UserError(f"command {exc}") from None
    key = f"hil/{args.station}/{access.COMMAND}" + (f"/{user}" if user else "")
    session = client_session(args)
    try:
        deadline = time.monotonic() + ROUTED_WAIT_S
        while not list(session.info.routers_zid()) and time.monotonic() < deadline:
            time.sleep(0.05)
        session.put(key, text)
        # the router handles one link's messages in order: an answer to this query means
        # the put above went on to the station before this process closes the session
        phase = next((json.loads(r.ok.payload.to_bytes()).get("phase", "?")
                      for r in session.get(f"hil/{args.station}/status", timeout=5.0)
                      if r.ok is not None), None)
        if phase is None:
            raise UserError(f"sent {text!r} on {key}, but station {args.station} did not "
                            "answer: is it on this network?")
        print(f"sent {text!r} on {key} (station {args.station} was in {phase})")
    finally:
        session.close()
    return 0
