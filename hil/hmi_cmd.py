"""``hil hmi``: the operator's page in the browser, served on 127.0.0.1.

The server (aiohttp) joins the Zenoh network as a client (``--connect``, with ``--profile``'s
credentials and TLS, as ``hil watch``), subscribes to ``hil/<station>/{state,stats,event,
summary}`` and hands what arrives to every open page over a WebSocket (``/ws``): events,
stats and summaries as they come, each station's state at most ``STATE_PUSH_S`` apart (the
newest; a page needs no 50 Hz). The page (``hil/hmi_page``: plain HTML, CSS and JS, all
served from here, nothing from a CDN) sends commands back over the same socket; the server
checks each as the bridge will (``hil.commands``) and puts it on the station's command key as
this session's user (``hil/<station>/command/<user>`` where the network authenticates), so the
bridge journals who sent it. Where the user may not command (a viewer), the page shows the
buttons disabled and the server refuses commands anyway.

Teleoperation: the jog buttons (and arrow keys) send ``jog x+`` and repeat it every
``JOG_REPEAT_MS`` while held; releasing, leaving the button or the page losing focus sends
``jog off``. A page whose socket closes while it jogs gets a ``jog off`` sent for it here; a
link lost beyond this server leaves the bridge's own dead-man (``lfd.jog_timeout_ms``), and the
PLC's watchdog below that.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import signal
import time
from collections import deque
from importlib import resources
from typing import Any

import zenoh
from aiohttp import WSMsgType, web

from hil import access
from hil import profile as profile_mod
from hil.commands import CommandError, Jog, parse
from hil.errors import UserError
from hil.watch_cmd import add_credentials, client_session

KINDS = ("state", "stats", "event", "summary")
STATE_PUSH_S = 0.05
EVENTS_KEPT = 200
"""Events of each station a newly opened page is given."""
JOG_REPEAT_MS = 100
"""How often the page repeats a held jog (the bridge's dead-man is ``lfd.jog_timeout_ms``,
300 ms by default: two repeats may be lost before the axis stops)."""
PAGE_FILES = {"/": ("index.html", "text/html"), "/hmi.js": ("hmi.js", "text/javascript"),
              "/hmi.css": ("hmi.css", "text/css")}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="router endpoint (default tcp/127.0.0.1:7447; repeatable)")
    parser.add_argument("--port", type=int, default=8080,
                        help="port on 127.0.0.1 (8080; 0: one from the OS)")
    parser.add_argument("--station", default="*", help="station name (default: all)")
    add_credentials(parser)


class Operator:
    """Who this server commands as, and whether the network lets them."""

    def __init__(self, args: argparse.Namespace) -> None:
        profile = profile_mod.load(profile_mod.find(args.profile), [*args.set]) \
            if args.profile else profile_mod.load(profile_mod.DEFAULT_PROFILE)
        auth = profile.telemetry.auth
        self.lengths = dict(profile.axes)
        self.user = auth.user if args.profile else None
        if self.user is None:
            self.may_command, self.why = True, "no authentication: anyone may command"
        elif not auth.operators or self.user in auth.operators:
            self.may_command, self.why = True, f"{self.user} is an operator"
        else:
            self.may_command, self.why = False, f"{self.user} is a viewer"

    def key(self, station: str) -> str:
        return access.command_key(station, self.user)


class Hub:
    """Samples from Zenoh's threads to the pages' sockets on the event loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self.pages: set[web.WebSocketResponse] = set()
        self.latest: dict[str, dict[str, Any]] = {}
        self.events: dict[str, deque[dict[str, Any]]] = {}
        self._pending_state: dict[str, dict[str, Any]] = {}

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh's thread: parse, then hand over to the loop."""
        parts = str(sample.key_expr).split("/")
        if len(parts) != 3 or parts[2] not in KINDS:
            return
        try:
            message = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if isinstance(message, dict):
            self.loop.call_soon_threadsafe(self._arrived, parts[1], parts[2], message)

    def _arrived(self, station: str, kind: str, message: dict[str, Any]) -> None:
        self.latest.setdefault(station, {})[kind] = message
        if kind == "state":
            self._pending_state[station] = message
            return
        if kind == "event":
            self.events.setdefault(station, deque(maxlen=EVENTS_KEPT)).append(message)
        self._send_all({"type": "sample", "station": station, "kind": kind,
                        "message": message})

    async def push_states(self) -> None:
        while True:
            await asyncio.sleep(STATE_PUSH_S)
            pending, self._pending_state = self._pending_state, {}
            for station, message in pending.items():
                self._send_all({"type": "sample", "station": station, "kind": "state",
                                "message": message})

    def snapshot(self) -> list[dict[str, Any]]:
        """What a page opened now is given first: the latest of every kind, recent events."""
        out = []
        for station, kinds in self.latest.items():
            for kind, message in kinds.items():
                if kind != "event":
                    out.append({"type": "sample", "station": station, "kind": kind,
                                "message": message})
            for event in self.events.get(station, ()):
                out.append({"type": "sample", "station": station, "kind": "event",
                            "message": event})
        return out

    def _send_all(self, payload: dict[str, Any]) -> None:
        text = json.dumps(payload)
        for page in list(self.pages):
            if not page.closed:
                self.loop.create_task(_send(page, text))


async def _send(page: web.WebSocketResponse, text: str) -> None:
    with contextlib.suppress(ConnectionError, RuntimeError):
        await page.send_str(text)


class Hmi:
    def __init__(self, session: zenoh.Session, operator: Operator, hub: Hub) -> None:
        self.session = session
        self.operator = operator
        self.hub = hub

    async def page_file(self, request: web.Request) -> web.Response:
        name, content_type = PAGE_FILES[request.path]
        text = resources.files("hil").joinpath("hmi_page", name).read_text()
        return web.Response(text=text, content_type=content_type,
                            headers={"Cache-Control": "no-store"})

    async def socket(self, request: web.Request) -> web.WebSocketResponse:
        ws = web.WebSocketResponse(heartbeat=5.0)
        await ws.prepare(request)
        op = self.operator
        await ws.send_str(json.dumps({
            "type": "hello", "user": op.user, "may_command": op.may_command, "why": op.why,
            "lengths": op.lengths, "jog_repeat_ms": JOG_REPEAT_MS}))
        for item in self.hub.snapshot():
            await ws.send_str(json.dumps(item))
        self.hub.pages.add(ws)
        jogging: str | None = None
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                reply, station, command = self.command(msg.data)
                if command is not None and isinstance(command, Jog):
                    jogging = None if command.axis is None else station
                await ws.send_str(json.dumps(reply))
        finally:
            self.hub.pages.discard(ws)
            if jogging is not None:  # the page went away holding a jog button
                self.session.put(op.key(jogging), "jog off")
        return ws

    def command(self, data: str) -> tuple[dict[str, Any], str, Any]:
        """A command from a page: checked, then put as this server's user; the reply."""
        try:
            request = json.loads(data)
            station, text = str(request["station"]), str(request["text"])
        except (ValueError, KeyError, TypeError):
            return {"type": "refused", "why": "not a command message"}, "", None
        if not self.operator.may_command:
            return ({"type": "refused", "text": text,
                     "why": f"{self.operator.why}: may not command"}, station, None)
        try:
            profile_mod.station_name(station, "station")
            command = parse(text, self.operator.lengths)
        except (CommandError, UserError) as exc:
            return {"type": "refused", "text": text, "why": str(exc)}, station, None
        self.session.put(self.operator.key(station), command.text)
        return {"type": "sent", "station": station, "text": command.text}, station, command


async def serve(args: argparse.Namespace, session: zenoh.Session, operator: Operator) -> None:
    loop = asyncio.get_running_loop()
    hub = Hub(loop)
    subscribers = [session.declare_subscriber(f"hil/{args.station}/{kind}", hub.on_sample)
                   for kind in KINDS]
    hmi = Hmi(session, operator, hub)
    app = web.Application()
    for path in PAGE_FILES:
        app.router.add_get(path, hmi.page_file)
    app.router.add_get("/ws", hmi.socket)
    runner = web.AppRunner(app, handle_signals=False)
    await runner.setup()
    site = web.TCPSite(runner, "127.0.0.1", args.port)
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        raise UserError(f"--port {args.port}: cannot listen on 127.0.0.1: "
                        f"{exc.strerror or exc}") from None
    port = runner.addresses[0][1]
    print(f"hmi on http://127.0.0.1:{port}/ (as {operator.user or 'anyone'}: "
          f"{operator.why})", flush=True)
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    pusher = loop.create_task(hub.push_states())
    try:
        await stop.wait()
    finally:
        pusher.cancel()
        for page in list(hub.pages):
            await page.close()
        await runner.cleanup()
        for subscriber in subscribers:
            subscriber.undeclare()


def run(args: argparse.Namespace) -> int:
    if not args.connect:
        args.connect = ["tcp/127.0.0.1:7447"]
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port {args.port}: not a port (0..65535)")
    operator = Operator(args)
    session = client_session(args)
    started = time.monotonic()
    try:
        asyncio.run(serve(args, session, operator))
    finally:
        session.close()
    print(f"hmi: stopped after {time.monotonic() - started:.0f} s")
    return 0
