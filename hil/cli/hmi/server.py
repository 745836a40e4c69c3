"""``hil hmi``: the operator's page in the browser, only for its own page and known people.

The server (aiohttp) joins the Zenoh network as a client (``--connect``, with ``--profile``'s
credentials and TLS, as ``hil watch``), subscribes to ``hil/<station>/{state,stats,event,
summary}`` and hands what arrives to every open page over a WebSocket (``/ws``): events,
stats and summaries as they come, each station's state at most ``STATE_PUSH_S`` apart (the
newest; a page needs no 50 Hz). The page (``hil/cli/hmi/page``: plain HTML, CSS and JS, all
served from here, nothing from a CDN) sends commands back over the same socket; the server
checks each as the bridge will (``hil.station.commands``) and puts it on the station's command
key as this session's network account (``hil/<station>/command/<user>`` where the network
authenticates) and, where people log in, under it the person who pressed the button
(``.../command/<user>/<person>``, journaled ``anna via hmi``). Where the account may not
command (a viewer on the network) or the person is a viewer, the page shows the buttons
disabled and the server refuses commands anyway.

Who may reach it (``hil.cli.hmi.door``): on 127.0.0.1 by default, with a token made at each start
(the printed URL carries it in its fragment, the page sends it as its socket's first message);
``--listen HOST:PORT`` beyond loopback only with TLS and people who log in (``--users``,
``hil.cli.hmi.users``, ``hil.cli.hmi.login``). Every request is checked for its Host and Origin
before anything of it is read, and no command is read from a socket before its first message
said who the page is.

Bounded: a page may send ``COMMANDS_PER_S`` messages a second (``COMMANDS_BURST`` at once;
a held jog sends 10), beyond that its socket is closed with a reason; the pages of one
credential (the token, or a person) together get ``CREDENTIAL_PER_S`` commands a second put,
beyond that a command is refused with a reason; at most ``MAX_PAGES`` are open; what waits
to be sent to a page is bounded (``Page``), and a page that does not read (no answer to the
heartbeat's ping, or a send stuck for ``PAGE_STALL_S``) is dropped and counted.

Teleoperation: the jog buttons (and arrow keys) send ``jog x+`` and repeat it every
``JOG_REPEAT_MS`` while held; releasing, leaving the button or the page losing focus sends
``jog off``. A page whose socket closes while it jogs (closed by the page, by this server for
a flood, a lapsed session, or a page that stopped reading) gets a ``jog off`` sent for it
here; a link lost beyond this server leaves the bridge's own dead-man (``lfd.jog_timeout_ms``),
and the PLC's watchdog below that.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import getpass
import json
import signal
import sys
import time
from importlib import resources
from pathlib import Path
from typing import Any

import zenoh
from aiohttp import WSCloseCode, WSMsgType, web

from hil.cli.client import add_credentials, client_session
from hil.cli.hmi.door import (
    CLOSE_LOGGED_OUT,
    CLOSE_SESSION_ENDED,
    IDLE_S,
    Address,
    Credential,
    Door,
    RefusalLog,
    Session,
    check_tls_files,
    log,
    read_token,
    tls_context,
)
from hil.cli.hmi.pages import (
    COMMANDS_BURST,
    COMMANDS_PER_S,
    CREDENTIAL_BURST,
    CREDENTIAL_PER_S,
    Bucket,
    Page,
    PageHub,
    close_all,
    cut,
)
from hil.cli.hmi.users import hash_password, read_people
from hil.comms import access
from hil.comms.senders import name_problem
from hil.config import profile as profile_mod
from hil.config.kit import station_name
from hil.errors import UserError
from hil.station import keys
from hil.station.commands import CommandError, Jog, parse, quote

KINDS = ("state", "stats", "event", "summary")

JOG_REPEAT_MS = 100
"""How often the page repeats a held jog (the bridge's dead-man is ``lfd.jog_timeout_ms``,
300 ms by default: two repeats may be lost before the axis stops)."""

MAX_PAGES = 32
"""Open pages at once (a panel and a few laptops; a handshake beyond it is refused, 503)."""

HEARTBEAT_S = 5.0
"""The WebSocket's ping; a page that does not answer within half of it is dropped."""

LISTEN_BACKLOG = 1024
"""Connections the kernel completes for the HMI before the server has accepted them (capped by
``net.core.somaxconn``). aiohttp's 128 is passed by a burst of logins sent at once: the kernel
then drops the handshake's last packet and the client retries after its 1 s retransmission
timeout, so an answer that is refused at once (429) arrives a second late. A burst larger than
this waits for the kernel's retransmission, as any server's would.
"""

MAX_MESSAGE_BYTES = 4096
"""The longest message a page may send (a command is at most 256 bytes)."""

CLOSE_TOO_FAST = WSCloseCode.POLICY_VIOLATION

PAGE_FILES = {"/": ("index.html", "text/html"), "/hmi.js": ("hmi.js", "text/javascript"),
              "/hmi.css": ("hmi.css", "text/css")}

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="router endpoint (default tcp/127.0.0.1:7447; repeatable)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--port", type=int, default=8080,
                       help="port on 127.0.0.1 (8080; 0: one from the OS)")
    where.add_argument("--listen", metavar="HOST:PORT",
                       help="listen there instead; beyond loopback only with --tls-certificate,"
                            " --tls-key and --users")
    parser.add_argument("--server-name", action="append", default=[], metavar="NAME",
                        help="a name browsers reach this server by (its Host header; "
                             "repeatable; needed for --listen 0.0.0.0:PORT)")
    parser.add_argument("--station", default="*", help="station name (default: all)")
    parser.add_argument("--token-file", type=Path, metavar="F",
                        help="the token kept by the plant (first line; mode 600) instead of "
                             "one made at start")
    parser.add_argument("--users", type=Path, metavar="F",
                        help="people who log in: name:scrypt$... a line (--hash-password)")
    parser.add_argument("--operator", action="append", default=[], metavar="NAME",
                        help="a person of --users who may command (repeatable); the rest view")
    parser.add_argument("--idle-logout", type=float, default=IDLE_S, metavar="S",
                        help=f"end a person's session after S seconds without activity "
                             f"({IDLE_S:g})")
    parser.add_argument("--tls-certificate", metavar="F", help="serve HTTPS: certificate (PEM)")
    parser.add_argument("--tls-key", metavar="F", help="serve HTTPS: its private key (PEM)")
    parser.add_argument("--hash-password", metavar="NAME",
                        help="print the --users line for NAME with the password read from "
                             "stdin, and exit")
    add_credentials(parser)

class Operator:
    """Which network account this server commands as, and whether the network lets it."""

    def __init__(self, args: argparse.Namespace) -> None:
        profile = profile_mod.load(args.profile, [*args.set]) \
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

    def speaker(self, session: Session | None) -> tuple[str | None, bool, str]:
        """For a page: the name shown, whether it may command, and why."""
        if session is None:
            return self.user, self.may_command, self.why
        shown = f"{session.person} via {self.user}" if self.user else session.person
        if session.role != "operator":
            return shown, False, f"{session.person} is a viewer"
        if not self.may_command:
            return shown, False, f"{session.person} is an operator, but the HMI's account " \
                                 f"{self.user} is a viewer on the network"
        return shown, True, f"{session.person} is an operator"

    def key(self, station: str, session: Session | None) -> str:
        return access.command_key(station, self.user, session.person if session else None)

class Hmi:
    def __init__(self, session: zenoh.Session, operator: Operator, hub: PageHub,
                 door: Door) -> None:
        self.session = session
        self.operator = operator
        self.hub = hub
        self.door = door
        self.knocking = 0
        """Sockets open whose first message has not yet said who they are (``MAX_PAGES``
        counts them: each for at most ``HELLO_S``)."""
        self.budgets: dict[str, Bucket] = {}
        self.over_budget = RefusalLog("commands refused over a credential's budget")

    async def page_file(self, request: web.Request) -> web.Response:
        name, content_type = PAGE_FILES[request.path]
        text = resources.files("hil.cli.hmi").joinpath("page", name).read_text()
        return web.Response(text=text, content_type=content_type)

    async def socket(self, request: web.Request) -> web.StreamResponse:
        if len(self.hub.pages) + self.knocking >= MAX_PAGES:
            return self.door.refuse(request, 503, f"{MAX_PAGES} pages are open already")
        ws = web.WebSocketResponse(heartbeat=HEARTBEAT_S, max_msg_size=MAX_MESSAGE_BYTES,
                                   timeout=2.0)
        await ws.prepare(request)
        self.knocking += 1
        try:
            credential = await self.door.admit(request, ws)
        finally:
            self.knocking -= 1
        if credential is None:
            return ws
        session = credential.session
        page = Page(ws, request, session)
        shown, may_command, why = self.operator.speaker(session)
        page.post(json.dumps({
            "type": "hello", "user": shown, "may_command": may_command, "why": why,
            "person": session.person if session else None,
            "role": session.role if session else None, "account": self.operator.user,
            "failed_logins": session.failed_before if session else 0,
            "lengths": self.operator.lengths, "jog_repeat_ms": JOG_REPEAT_MS}))
        for text in self.hub.snapshot():
            page.post(text)
        self.hub.pages.add(page)
        pump = asyncio.get_running_loop().create_task(page.pump())
        jogging: str | None = None
        try:
            async for msg in ws:
                if not page.budget.take():
                    log(f"closed the page of {shown or 'anyone'} from {page.peer}: more than "
                        f"{COMMANDS_PER_S:g} commands a second ({page.passed} passed)")
                    await ws.close(code=CLOSE_TOO_FAST, message=(
                        f"more than {COMMANDS_PER_S:g} commands a second "
                        f"({COMMANDS_BURST} at once): closed by the HMI").encode())
                    break
                if session is not None:
                    if not self.door.alive(session):  # lapsed before the sweep saw it
                        await ws.close(code=CLOSE_SESSION_ENDED,
                                       message=f"session ended: {session.ended}".encode())
                        break
                    session.last_active = time.monotonic()
                if msg.type != WSMsgType.TEXT:
                    continue
                if session is not None and is_logout(msg.data):
                    self.door.end(session, "logged out")
                    await ws.close(code=CLOSE_LOGGED_OUT, message=b"logged out")
                    break
                reply, station, command = self.command(msg.data, credential, page, jogging)
                if reply is None:
                    continue
                if command is not None:
                    page.passed += 1
                    if isinstance(command, Jog):
                        jogging = None if command.axis is None else station
                page.post(json.dumps(reply))
        finally:
            self.hub.pages.discard(page)
            pump.cancel()
            if jogging is not None:  # the page went away holding a jog button
                self.session.put(self.operator.key(jogging, session), "jog off")
            self._dropped(page, ws)
        return ws

    def _dropped(self, page: Page, ws: web.WebSocketResponse) -> None:
        """Count and name a page let go because it did not read, and cut its connection:
        closed politely, it would keep what it left unsent until the peer reads it, for
        ever if it never does."""
        if page.dropped is None and isinstance(ws.exception(), TimeoutError):
            page.dropped = f"no answer to a ping within {HEARTBEAT_S / 2:g} s (not reading)"
        if page.dropped is not None:
            cut(page.transport)
            self.hub.dropped += 1
            log(f"dropped the page of {page.peer}: {page.dropped} ({self.hub.dropped} "
                "dropped so far)")

    def command(self, data: str, credential: Credential, page: Page, jogging: str | None
                ) -> tuple[dict[str, Any] | None, str, Any]:
        """A message from a page: a command checked, within its credential's budget, then put
        as this server's account (and the person); the reply. None for a sign of activity
        (``{"type": "active"}``)."""
        session = credential.session
        try:
            request = json.loads(data)
            if isinstance(request, dict) and request.get("type") == "active":
                return None, "", None
            station, text = str(request["station"]), str(request["text"])
        except (ValueError, KeyError, TypeError):
            return {"type": "refused", "why": "not a command message"}, "", None
        _, may_command, why = self.operator.speaker(session)
        if not may_command:
            return {"type": "refused", "text": text, "why": f"{why}: may not command"}, \
                station, None
        try:
            station_name(station, "station")
            command = parse(text, self.operator.lengths)
        except (CommandError, UserError) as exc:
            return {"type": "refused", "text": text, "why": str(exc)}, station, None
        ends_own_jog = isinstance(command, Jog) and command.axis is None and station == jogging
        if not self.budget(credential.key).take() and not ends_own_jog:
            over = (f"more than {CREDENTIAL_PER_S:g} commands a second from "
                    f"{credential.key}'s pages together")
            self.over_budget(f"refused {quote(command.text)} from the page of "
                             f"{credential.key} at {page.peer}: {over}")
            return {"type": "refused", "text": text, "why": f"{over}: not sent"}, station, None
        self.session.put(self.operator.key(station, session), command.text)
        return {"type": "sent", "station": station, "text": command.text}, station, command

    def budget(self, key: str) -> Bucket:
        """The budget of a credential's pages together (one per person and the token)."""
        if key not in self.budgets:
            self.budgets[key] = Bucket(CREDENTIAL_PER_S, CREDENTIAL_BURST)
        return self.budgets[key]

    async def end_idle_sessions(self) -> None:
        """Every second: the pages of sessions that ended (idle, logged out) are closed."""
        while True:
            await asyncio.sleep(1.0)
            self.door.sweep()
            for page in list(self.hub.pages):
                if page.session is not None and not self.door.alive(page.session):
                    await close_all([page], CLOSE_SESSION_ENDED,
                                    f"session ended: {page.session.ended}")

def is_logout(data: str) -> bool:
    with contextlib.suppress(ValueError):
        message = json.loads(data)
        return isinstance(message, dict) and message.get("type") == "logout"
    return False

async def no_icon(request: web.Request) -> web.Response:
    """The page has no icon: answered, so the browser's asking is no refusal in the log."""
    return web.Response(status=204)

def make_door(args: argparse.Namespace) -> tuple[Door, Address]:
    """Where to listen and who may come in, every mistake a ``UserError`` before anything
    starts."""
    listen = Address.parse(args.listen, "--listen") if args.listen else \
        Address("127.0.0.1", args.port)
    if not args.listen and not 0 <= args.port <= 65535:
        raise UserError(f"--port {args.port}: not a port (0..65535)")
    tls = args.tls_certificate is not None or args.tls_key is not None
    if not listen.loopback:
        missing = [what for what, given in (("TLS (--tls-certificate, --tls-key)", tls),
                                            ("people who log in (--users)", args.users))
                   if not given]
        if missing:
            raise UserError(f"--listen {args.listen}: beyond loopback only with TLS and people "
                            f"who log in; missing {' and '.join(missing)}")
    check_tls_files(args.tls_certificate, args.tls_key)
    if listen.wildcard and not args.server_name:
        raise UserError(f"--listen {args.listen}: on every address, --server-name must say "
                        "which names browsers use (the Host header checked)")
    for name in args.server_name:
        if not name or not all(c.isalnum() or c in "-.:" for c in name):
            raise UserError(f"--server-name {name!r}: a host name or an IP address")
    if args.operator and args.users is None:
        raise UserError("--operator: only with --users")
    if args.token_file is not None and args.users is not None:
        raise UserError("--token-file: not with --users (people log in instead)")
    if not args.idle_logout > 0:
        raise UserError(f"--idle-logout {args.idle_logout:g}: must be more than 0 s")
    for name in args.operator:
        problem = name_problem(name)
        if problem is not None:
            raise UserError(f"--operator {name!r}: {problem}")
    people = read_people(args.users, args.operator) if args.users is not None else None
    token = read_token(args.token_file) if args.token_file is not None else None
    return Door(listen, tls, args.server_name, token, people, args.idle_logout), listen

async def serve(args: argparse.Namespace, session: zenoh.Session, operator: Operator,
                door: Door, listen: Address) -> None:
    loop = asyncio.get_running_loop()
    hub = PageHub(loop)
    subscribers = [session.declare_subscriber(keys.of(args.station, kind), hub.on_sample)
                   for kind in keys.KINDS]
    hmi = Hmi(session, operator, hub, door)
    app = web.Application(middlewares=[door.middleware], client_max_size=16 * 1024)
    app.on_response_prepare.append(door.headers)
    for path in PAGE_FILES:
        app.router.add_get(path, hmi.page_file)
    app.router.add_get("/ws", hmi.socket)
    app.router.add_get("/favicon.ico", no_icon)
    if door.people is not None:
        app.router.add_get("/login", door.show_login)
        app.router.add_post("/login", door.login)
    runner = web.AppRunner(app, handle_signals=False, access_log=None)
    await runner.setup()
    context = tls_context(args.tls_certificate, args.tls_key) \
        if args.tls_certificate is not None else None
    site = web.TCPSite(runner, listen.host, listen.port, ssl_context=context,
                       backlog=LISTEN_BACKLOG)
    try:
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        raise UserError(f"cannot listen on {listen}: {exc.strerror or exc}") from None
    door.bound(runner.addresses[0][1])
    who = (f"people log in: {len(door.people.hashes)} in {door.people.path}, operators "
           f"{', '.join(sorted(door.people.operators)) or 'none'}; " if door.people else "") \
        + ("the token of --token-file; " if door.token_kept else "") \
        + f"as {operator.user or 'anyone'}: {operator.why}"
    print(f"hmi on {door.url} ({who})", flush=True)
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    tasks = [loop.create_task(hub.push_states()), loop.create_task(hmi.end_idle_sessions())]
    try:
        await stop.wait()
    finally:
        for task in tasks:
            task.cancel()
        await close_all(list(hub.pages), reason="the HMI stops")
        await runner.cleanup()
        for subscriber in subscribers:
            subscriber.undeclare()

def print_hashed(name: str) -> int:
    """``--hash-password NAME``: the users file's line, the password from stdin."""
    problem = name_problem(name)
    if problem is not None:
        raise UserError(f"--hash-password {name!r}: {problem}")
    if sys.stdin.isatty():
        password = getpass.getpass(f"password for {name}: ")
        if getpass.getpass("again: ") != password:
            raise UserError("--hash-password: the two passwords differ")
    else:
        password = sys.stdin.readline().rstrip("\r\n")
    if not password:
        raise UserError("--hash-password: an empty password")
    print(f"{name}:{hash_password(password)}")
    return 0

def run(args: argparse.Namespace) -> int:
    if args.hash_password is not None:
        return print_hashed(args.hash_password)
    if not args.connect:
        args.connect = ["tcp/127.0.0.1:7447"]
    door, listen = make_door(args)
    operator = Operator(args)
    session = client_session(args)
    started = time.monotonic()
    try:
        asyncio.run(serve(args, session, operator, door, listen))
    finally:
        session.close()
    print(f"hmi: stopped after {time.monotonic() - started:.0f} s")
    return 0
