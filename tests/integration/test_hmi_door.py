"""The HMI as a door to the machine: only its own page may use it, only known people may
command through it, each command names the person, and it stays bounded. ``hil hmi`` in its
own process; the attacks made as they would be: a page of another origin in headless
Chromium (served by a second server, its own process), raw HTTP and WebSocket requests, a
page flooding commands, pages that never read. What reaches the station is checked with a
Zenoh subscriber of the test's own and with the bridge's journal."""

import base64
import contextlib
import hashlib
import http.client
import json
import os
import queue
import re
import socket
import ssl
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from urllib.parse import urlencode

import pytest
import websockets.sync.client
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from websockets.exceptions import ConnectionClosed, InvalidStatus

from hil.comms.telemetry import session_config
from integration.browser import CHROMIUM_FLAGS, browser, chromium_path  # noqa: F401
from integration.certs import Authority
from integration.hmi_helpers import (
    NO_TUTOR,
    SIMULATED,
    TOKEN_URL,
    bridge,
    hmi,
    let_in,
    open_page,
    wait_js,
    wait_live,
)
from integration.procs import (
    HIL,
    MARGIN_S,
    Events,
    Process,
    read_journal,
    start_router,
    telemetry_endpoint,
    wait_until,
)

STATION = "gantry1"
COMMAND_KEY = f"hil/{STATION}/command"
QUIET_S = 2.0
"""How long a refused command is given to show up anyway on the command key (it takes a few
ms through the router when it is sent)."""


# --- helpers: another origin, raw HTTP, raw WebSocket handshakes ---------------------------

class OtherOrigin:
    """A second web server (Python's ``http.server``, its own process) on another port of
    127.0.0.1: another origin, serving the pages an attacker would."""

    def __init__(self, folder: Path) -> None:
        self.popen = subprocess.Popen(
            [sys.executable, "-u", "-m", "http.server", "0", "--bind", "127.0.0.1",
             "--directory", str(folder)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            text=True)
        lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x) for x in self.popen.stdout],
                         daemon=True).start()
        try:
            first = lines.get(timeout=30)
        except queue.Empty:
            raise AssertionError("http.server did not say where it serves") from None
        self.port = int(re.search(r"port (\d+)", first).group(1))
        self.origin = f"http://127.0.0.1:{self.port}"

    def stop(self) -> None:
        self.popen.terminate()
        self.popen.wait(10)


def request(port, path, headers=None, method="GET", body=None, context=None, host=None):
    """One HTTP request to 127.0.0.1:port: (status, headers, body)."""
    conn = (http.client.HTTPSConnection("127.0.0.1", port, context=context, timeout=30)
            if context is not None else http.client.HTTPConnection("127.0.0.1", port,
                                                                   timeout=30))
    try:
        conn.putrequest(method, path, skip_host=True)
        conn.putheader("Host", host or f"127.0.0.1:{port}")
        for key, value in (headers or {}).items():
            conn.putheader(key, value)
        if body is not None:
            conn.putheader("Content-Length", str(len(body)))
        conn.endheaders(body)
        response = conn.getresponse()
        return response.status, response.headers, response.read().decode()
    finally:
        conn.close()


def masked_text_frame(text):
    """One WebSocket text frame as a client sends it (RFC 6455: FIN, masked)."""
    data, mask = text.encode(), os.urandom(4)
    assert len(data) < 126
    return bytes([0x81, 0x80 | len(data)]) + mask + bytes(b ^ mask[i % 4]
                                                          for i, b in enumerate(data))


def ws_handshake(port, path, host=None, origin=None, cookie=None, rcvbuf=None):
    """A WebSocket handshake by hand: (the socket, the status). ``rcvbuf``: a small receive
    buffer, for a page that will never read."""
    sock = socket.socket()
    if rcvbuf is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.settimeout(30)
    sock.connect(("127.0.0.1", port))
    lines = [f"GET {path} HTTP/1.1", f"Host: {host or f'127.0.0.1:{port}'}",
             "Upgrade: websocket", "Connection: Upgrade", "Sec-WebSocket-Version: 13",
             f"Sec-WebSocket-Key: {base64.b64encode(os.urandom(16)).decode()}"]
    lines += [f"Origin: {origin}"] if origin else []
    lines += [f"Cookie: {cookie}"] if cookie else []
    sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head and len(head) < 16384:
        chunk = sock.recv(1)  # a byte at a time: nothing after the head is taken
        if not chunk:
            break
        head += chunk
    return sock, int(head.split(b" ", 2)[1])


def one_line_error(args):
    r = subprocess.run([*HIL, "hmi", *args], capture_output=True, text=True, timeout=60)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and not r.stdout
    return lines[0]


def spki_pin(certificate: Path) -> str:
    """Chromium's ``--ignore-certificate-errors-spki-list`` entry: this certificate's key
    accepted, no other (the test's CA is not in the browser's store)."""
    cert = x509.load_pem_x509_certificate(certificate.read_bytes())
    der = cert.public_key().public_bytes(serialization.Encoding.DER,
                                         serialization.PublicFormat.SubjectPublicKeyInfo)
    return base64.b64encode(hashlib.sha256(der).digest()).decode()


def hashed_people(tmp_path, **passwords):
    """The HMI's users file, each line made by ``hil hmi --hash-password`` as a plant would."""
    lines = []
    for person, password in passwords.items():
        r = subprocess.run([*HIL, "hmi", "--hash-password", person], input=password + "\n",
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        lines.append(r.stdout.strip())
    path = tmp_path / "people.txt"
    path.write_text("\n".join(lines) + "\n")
    return path


class Panel:
    """``hil hmi`` over TLS with people who log in, and a Chromium that trusts its
    certificate only."""

    def __init__(self, tmp_path, browser, endpoint, *extra):  # noqa: F811
        ca = Authority(tmp_path, "plant-ca")
        issued = ca.issue("hmi-panel")
        self.tls = ssl.create_default_context(cafile=str(ca.path))
        self.process = Process(["hmi", "--listen", "127.0.0.1:0", "--connect", endpoint,
                                "--tls-certificate", str(issued.certificate),
                                "--tls-key", str(issued.private_key), *extra], "hmi")
        match = self.process.wait_for(r"hmi on (https://127\.0\.0\.1:(\d+)/) ", 30)
        self.url, self.port = match.group(1), int(match.group(2))
        self.origin = self.url.rstrip("/")
        self.browser = browser.browser_type.launch(
            executable_path=chromium_path(),
            args=[*CHROMIUM_FLAGS, f"--ignore-certificate-errors-spki-list="
                                   f"{spki_pin(issued.certificate)}"])

    def log_in(self, person, password):
        page = self.browser.new_page(viewport={"width": 1400, "height": 950})
        page.goto(self.url)
        page.wait_for_url(self.url + "login", timeout=30_000)  # no session: to the login
        page.fill("#login-user", person)
        page.fill("#login-password", password)
        page.click("#login-submit")
        page.wait_for_url(self.url, timeout=30_000)
        wait_live(page, 30)
        return page

    def post_login(self, person, password):
        body = urlencode({"user": person, "password": password}).encode()
        return request(self.port, "/login", {"Origin": self.origin, "Content-Type":
                                             "application/x-www-form-urlencoded"},
                       "POST", body, self.tls)

    def stop(self):
        self.browser.close()
        self.process.stop()


def authed(endpoint, user, password):
    config = session_config("client", [], [endpoint])
    config.insert_json5("transport/auth/usrpwd", json.dumps({"user": user,
                                                             "password": password}))
    return config


# --- only its own page -------------------------------------------------------------------

ATTACK = """<!doctype html>
<html><body><h1>another site</h1>
<iframe id="hmi" src="http://127.0.0.1:{port}/" width="900" height="600"></iframe>
<script>
window.attack = {{opened: false, closed: null}};
const ws = new WebSocket("ws://127.0.0.1:{port}/ws");
ws.onopen = () => {{
  window.attack.opened = true;
  ws.send(JSON.stringify({{type: "command", station: "{station}", text: "jog x+"}}));
  ws.send(JSON.stringify({{type: "command", station: "{station}", text: "stop"}}));
}};
ws.onclose = (e) => {{ window.attack.closed = e.code; }};
</script></body></html>
"""


def test_a_page_of_another_origin_can_neither_command_nor_frame_the_hmi(
        tmp_path, procs, browser):  # noqa: F811
    router, endpoint = start_router()
    procs.append(router)
    watcher = Events(endpoint)  # every put on hil/*/command/**, as the network carries it
    procs.append(watcher)
    server, url = hmi(endpoint)
    procs.append(server)
    port = int(re.search(TOKEN_URL, f"hmi on {url} ").group(2))
    (tmp_path / "attack.html").write_text(ATTACK.format(port=port, station=STATION))
    other = OtherOrigin(tmp_path)
    procs.append(other)

    # the operator's own page, in the same browser: the page holds the token
    context = browser.new_context()
    own = context.new_page()
    own.goto(url)
    wait_live(own)
    assert own.url == url.split("#")[0]  # the token is taken from the URL's fragment

    def own_command(text):
        before = len(watcher.commands_on(COMMAND_KEY))
        own.evaluate(f"ws.send(JSON.stringify({{type: 'command', station: '{STATION}', "
                     f"text: '{text}'}}))")
        wait_until(lambda: watcher.commands_on(COMMAND_KEY)[before:] == [(COMMAND_KEY, text)],
                   10, f"the own page's {text!r} on the command key")

    own_command("jog off")  # the control: the subscriber sees what the page sends

    attacker = context.new_page()
    attacker.goto(f"{other.origin}/attack.html")
    wait_js(attacker, "window.attack.closed !== null", 10)
    assert attacker.evaluate("window.attack.opened") is False
    server.wait_for(rf"refused GET '/ws' from 127\.0\.0\.1: Origin "
                    rf"'http://127\.0\.0\.1:{other.port}' is not this server's", 10)
    time.sleep(QUIET_S)
    assert watcher.commands_on(COMMAND_KEY) == [(COMMAND_KEY, "jog off")], \
        "a command of the other origin's page reached the command key"

    # the HMI in the other site's frame: not rendered (frame-ancestors, X-Frame-Options)
    frame_ = attacker.frame_locator("#hmi")
    assert attacker.locator("#hmi").count() == 1
    framed = [f for f in attacker.frames if f != attacker.main_frame]
    assert len(framed) == 1
    attacker.wait_for_load_state("load", timeout=30_000)  # the frame's load included
    assert not framed[0].url.startswith(f"http://127.0.0.1:{port}"), framed[0].url
    assert frame_.locator("#phase").count() == 0

    own_command("jog off")  # the own page still commands
    attacker.close()
    own.close()
    context.close()


def closed_with(ws, timeout=10):
    """(code, reason) the server closed a socket with, read as a page would (bounded)."""
    with pytest.raises(ConnectionClosed) as closed:
        for _ in range(100):
            ws.recv(timeout=timeout)
    return (closed.value.rcvd.code, closed.value.rcvd.reason) if closed.value.rcvd else None


RECORDER = r"""
import http.server, json
PAGE = b'''<!doctype html><html><body><h1>another local server</h1><script>
fetch("/beacon", {method: "POST", body: JSON.stringify({cookie: document.cookie,
  referrer: document.referrer, storage: JSON.stringify(sessionStorage), url: location.href})});
</script></body></html>'''
class Recorder(http.server.BaseHTTPRequestHandler):
    def record(self, body=""):
        print(json.dumps({"method": self.command, "path": self.path, "body": body,
                          "headers": [[k, v] for k, v in self.headers.items()]}), flush=True)
    def do_GET(self):
        self.record()
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.end_headers()
        self.wfile.write(PAGE)
    def do_POST(self):
        self.record(self.rfile.read(int(self.headers.get("Content-Length", 0))).decode())
        self.send_response(204)
        self.end_headers()
    def log_message(self, *args):
        pass
server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Recorder)
print(f"recording on {server.server_port}", flush=True)
server.serve_forever()
"""
"""Another local web server (its own process): prints every request it gets, headers and
all, and its page reports what its script can see (cookies, referrer, sessionStorage)."""


@pytest.mark.parametrize("who", ["token", "session"])
def test_another_local_server_the_browser_opens_receives_no_credential_of_the_hmi(
        tmp_path, procs, browser, who):  # noqa: F811
    """The HMI opened with its URL (the token's, or a person's login without TLS, on
    loopback), then another server on another port of 127.0.0.1 opened by the same Chromium,
    in a new tab and from the HMI's own tab."""
    router, endpoint = start_router()
    procs.append(router)
    if who == "token":
        server, url = hmi(endpoint)
    else:
        people = hashed_people(tmp_path, anna="anna-secret")
        server = Process(["hmi", "--port", "0", "--connect", endpoint, "--users", str(people),
                          "--operator", "anna"], "hmi")
        url = server.wait_for(r"hmi on (http://127\.0\.0\.1:\d+/) ", 30).group(1)
    procs.append(server)
    recorder = Process([], "recorder", program=[sys.executable, "-u", "-c", RECORDER])
    procs.append(recorder)
    other = "http://127.0.0.1:" + recorder.wait_for(r"recording on (\d+)", 30).group(1)

    context = browser.new_context()
    own = context.new_page()
    own.goto(url)
    if who == "session":
        own.wait_for_url(url + "login", timeout=30_000)
        own.fill("#login-user", "anna")
        own.fill("#login-password", "anna-secret")
        own.click("#login-submit")
    wait_live(own, 30)
    base = url.split("#")[0]
    assert own.url == base  # the fragment taken out of the address
    secret = json.loads(own.evaluate("sessionStorage.getItem('hil-hmi-credential')"))[who]
    assert len(secret) >= 40 and (who == "session" or secret in url)
    assert context.cookies() == []  # nothing for any port of 127.0.0.1
    # the control: a cookie of 127.0.0.1 reaches the other server, whatever the port
    context.add_cookies([{"name": "control", "value": "seen", "url": base}])

    tab = context.new_page()
    tab.goto(f"{other}/?opened=in-a-tab")
    own.evaluate(f"location.href = {json.dumps(other + '/?opened=from-the-hmi')}")
    own.wait_for_url(f"{other}/?opened=from-the-hmi", timeout=30_000)

    def records():
        return [json.loads(line) for line in list(recorder.lines) if line.startswith("{")]
    wait_until(lambda: sum(r["path"] == "/beacon" for r in records()) == 2, 30,
               "both pages of the other server reporting")
    got = records()
    assert {r["path"] for r in got} >= {"/?opened=in-a-tab", "/?opened=from-the-hmi"}
    cookies = [v for r in got for k, v in r["headers"] if k.lower() == "cookie"]
    assert cookies and set(cookies) == {"control=seen"}, cookies  # no hil-hmi cookie
    referers = [v for r in got for k, v in r["headers"] if k.lower() == "referer"]
    assert all(v.startswith(other + "/") for v in referers), referers  # none of the HMI's
    reports = [json.loads(r["body"]) for r in got if r["path"] == "/beacon"]
    assert {(b["cookie"], b["storage"]) for b in reports} == {("control=seen", "{}")}
    assert secret not in json.dumps(got)  # in no URL, header or body it got
    tab.close()
    own.close()
    context.close()


def test_another_host_no_token_and_a_wrong_token_are_refused(tmp_path, procs):
    router, endpoint = start_router()
    procs.append(router)
    watcher = Events(endpoint)
    procs.append(watcher)
    server, url = hmi(endpoint)
    procs.append(server)
    _, port, token = re.search(TOKEN_URL, f"hmi on {url} ").groups()
    port = int(port)
    origin = f"http://127.0.0.1:{port}"

    # DNS rebinding: a name of another domain resolving to 127.0.0.1: the page and the socket
    status, _, body = request(port, "/", host=f"attacker.example:{port}")
    assert status == 400 and "Host 'attacker.example:" in body
    server.wait_for(r"refused GET '/' from 127\.0\.0\.1: Host 'attacker\.example:\d+' is "
                    r"not this server", 10)
    sock, status = ws_handshake(port, "/ws", host=f"attacker.example:{port}",
                                origin=f"http://attacker.example:{port}")
    sock.close()
    assert status == 400

    # the page's files: the same for everyone, no credential asked and none in them, no cookie
    for path in ("/", "/hmi.js", "/hmi.css", f"/?token={token}"):
        status, headers, body = request(port, path)
        assert status == 200 and token not in body and "Set-Cookie" not in headers, path
    csp = headers["Content-Security-Policy"]
    assert "frame-ancestors 'none'" in csp and "script-src 'self'" in csp
    assert "connect-src 'self'" in csp and headers["X-Frame-Options"] == "DENY"

    # the socket: only with its own Origin ...
    for given_origin in (None, "http://127.0.0.1:1", "null"):
        sock, status = ws_handshake(port, "/ws", origin=given_origin)
        sock.close()
        assert status == 403, given_origin
    server.wait_for(r"refused GET '/ws' from 127\.0\.0\.1: no Origin", 10)
    # ... and let in by its first message only: a command first, no token, a wrong one, the
    # token in the handshake's query (what the old URL did), nothing at all: closed with the
    # reason, and the command sent after the first message never read
    stop = json.dumps({"type": "command", "station": STATION, "text": "stop"})
    for first, why in ((stop, "the first message must be the page's hello"),
                       (json.dumps({"type": "hello"}), "no token (open the URL hil hmi printed)"),
                       (json.dumps({"type": "hello", "token": "x" * len(token)}),
                        "a wrong token"),
                       (None, "no hello within 5 s")):
        with websockets.sync.client.connect(f"ws://127.0.0.1:{port}/ws?token={token}",
                                            origin=origin, open_timeout=30) as ws:
            if first is not None:
                ws.send(first)
                # the server may have closed on the first message already (a quick server, or a
                # client the host held up): then the command is not even sent, unread either way
                with contextlib.suppress(ConnectionClosed):
                    ws.send(stop)
            assert closed_with(ws) == (4003, why), why
        server.wait_for(rf"refused GET '/ws' from 127\.0\.0\.1: {re.escape(why)}", 10)
    time.sleep(QUIET_S)
    assert watcher.commands_on(COMMAND_KEY) == [], "a command of a socket not let in was put"

    # the token as the first message: let in, and its command goes out
    with let_in(port, {"token": token}) as ws:
        ws.send(json.dumps({"type": "command", "station": STATION, "text": "jog off"}))
        reply = json.loads(ws.recv(timeout=10))
    assert reply == {"type": "sent", "station": STATION, "text": "jog off"}, reply
    wait_until(lambda: watcher.commands_on(COMMAND_KEY) == [(COMMAND_KEY, "jog off")], 10,
               "the let-in page's jog off on the command key")


def test_a_token_kept_by_the_plant_must_be_its_owners_alone(tmp_path, procs):
    router, endpoint = start_router()
    procs.append(router)
    token_file = tmp_path / "hmi.token"
    token_file.write_text("plant-token-0123456789-abcdef\n")
    token_file.chmod(0o644)
    line = one_line_error(["--port", "0", "--connect", endpoint, "--token-file",
                           str(token_file)])
    assert "--token-file" in line and "group or others" in line and "chmod 600" in line
    token_file.chmod(0o600)
    server = Process(["hmi", "--port", "0", "--connect", endpoint, "--token-file",
                      str(token_file)], "hmi")
    procs.append(server)
    port = int(server.wait_for(r"hmi on http://127\.0\.0\.1:(\d+)/ ", 30).group(1))
    assert "plant-token" not in "\n".join(server.lines)  # a kept token is not printed
    with let_in(port, {"token": "plant-token-0123456789-abcdef"}):
        pass
    made_up = "made-up-token-0123456789-abcdef"
    with websockets.sync.client.connect(f"ws://127.0.0.1:{port}/ws", open_timeout=30,
                                        origin=f"http://127.0.0.1:{port}") as ws:
        ws.send(json.dumps({"type": "hello", "token": made_up}))
        assert closed_with(ws) == (4003, "a wrong token")


def test_beyond_loopback_only_with_tls_and_people_who_log_in(tmp_path):
    ca = Authority(tmp_path, "plant-ca")
    issued = ca.issue("panel")
    tls = ["--tls-certificate", str(issued.certificate), "--tls-key", str(issued.private_key)]
    people = hashed_people(tmp_path, anna="anna-secret")
    for extra, missing in (([], "missing TLS (--tls-certificate, --tls-key) and people"),
                           (tls, "missing people who log in (--users)"),
                           (["--users", str(people)], "missing TLS")):
        line = one_line_error(["--listen", "0.0.0.0:0", *extra])
        assert line.startswith("hil hmi: error: --listen 0.0.0.0:0: beyond loopback only "
                               "with TLS and people who log in") and missing in line, line
    line = one_line_error(["--listen", "0.0.0.0:0", *tls, "--users", str(people)])
    assert "--server-name" in line  # which Host to accept on every address
    clear = tmp_path / "clear.txt"
    clear.write_text("anna:anna-secret\n")
    line = one_line_error(["--listen", "127.0.0.1:0", *tls, "--users", str(clear)])
    assert f"{clear}:1: the password is not hashed" in line and "--hash-password" in line
    line = one_line_error(["--users", str(people), "--operator", "bert"])
    assert "--operator bert: not a user of" in line


# --- known people, named in the journal ------------------------------------------------

def network_users(tmp_path):
    """The network's users (Zenoh's dictionary, in clear, read by Zenoh): the HMI's account
    ``hmi`` and an operator ``op`` may command, ``view`` may look."""
    path = tmp_path / "network-users.txt"
    path.write_text("op:op-secret\nview:view-secret\nhmi:hmi-secret\n")
    (tmp_path / "hmi.password").write_text("hmi-secret\n")
    return path


def test_anna_logs_in_over_tls_jogs_x_and_the_journal_names_her_a_viewer_may_not(
        tmp_path, procs, browser):  # noqa: F811
    users = network_users(tmp_path)
    auth = ["--set", f'telemetry.auth.users_file="{users}"',
            "--set", 'telemetry.auth.operators=["op", "hmi"]']
    run = bridge(tmp_path, *NO_TUTOR, "--listen", "tcp/127.0.0.1:0", *auth, timeout="150")
    procs.append(run)
    endpoint = telemetry_endpoint(run)
    watcher = Events(endpoint, STATION, authed(endpoint, "view", "view-secret"))
    procs.append(watcher)
    people = hashed_people(tmp_path, anna="anna-secret", bert="bert-secret")
    panel = Panel(tmp_path, browser, endpoint, "--users", str(people), "--operator", "anna",
                  "--profile", "gantry-emulated", *auth,
                  "--set", 'telemetry.auth.user="hmi"',
                  "--set", f'telemetry.auth.password_file="{tmp_path / "hmi.password"}"')
    procs.append(panel)
    assert "as hmi: hmi is an operator" in panel.process.lines[0]

    page = panel.log_in("anna", "anna-secret")
    assert page.text_content("#user") == "anna via hmi: anna is an operator"
    wait_js(page, "document.getElementById('phase').textContent === 'DEMO_X'", 90)
    since = watcher.count()
    page.hover("#jog-x-plus")
    page.mouse.down()
    watcher.wait_event(r"^jog x\+: the HMI drives x", 10, since)
    time.sleep(0.6)  # held: the page repeats the jog every 100 ms
    page.mouse.up()
    watcher.wait_event(r"^jog x\+ ended: released", 10, since)
    named = [m["text"] for m in watcher.of("event")[since:] if "command from" in m["text"]]
    assert named == ["command from anna via hmi: jog x+", "command from anna via hmi: jog off"]

    # bert, a viewer: the buttons disabled, his jog refused by the HMI, nothing put
    viewer = panel.log_in("bert", "bert-secret")
    wait_js(viewer, "document.getElementById('phase').textContent === 'DEMO_X'", 30)
    assert "bert is a viewer" in viewer.text_content("#user")
    for button in ("#stop", "#jog-x-plus", "#jog-x-minus"):
        assert viewer.is_disabled(button), button
    viewer.evaluate("send('jog x+')")
    wait_js(viewer, "document.getElementById('reply').textContent.includes('refused')", 10)
    assert "bert is a viewer: may not command" in viewer.text_content("#reply")
    viewer.click("#logout-button")  # and out: the session ends there and then
    viewer.wait_for_url(f"{panel.url}login?why=out", timeout=30_000)
    panel.process.wait_for(r"session of bert ended: logged out", 10)

    # the network vouches for the account only: op may name anna under its own account,
    # never under the HMI's (the router drops that put)
    op = Events(endpoint, STATION, authed(endpoint, "op", "op-secret"))
    procs.append(op)
    op.put(f"{COMMAND_KEY}/hmi/mallory", "jog off")
    op.put(f"{COMMAND_KEY}/op/anna", "jog off")
    watcher.wait_event(r"^command from anna via op: jog off$", 10)

    page.click("#stop")
    assert run.wait(MARGIN_S) == 1  # stopped by anna during the demonstration
    watcher.wait_event(r"^command from anna via hmi: stop$", 10)
    time.sleep(QUIET_S)
    keys = {k for k, _ in watcher.commands_on(COMMAND_KEY)}
    assert keys == {f"{COMMAND_KEY}/hmi/anna", f"{COMMAND_KEY}/op/anna"}, keys  # no bert,
    # no mallory
    _, records = read_journal(tmp_path / "run" / "journal.jsonl")
    by = [(c, b) for r in records for c, b in zip(r["cmd"], r.get("by", []), strict=True)]
    jogs = [b for c, b in by if c == "jog x+"]
    assert len(jogs) >= 3 and set(jogs) == {"anna via hmi"}
    assert ("jog off", "anna via op") in by and ("stop", "anna via hmi") in by
    assert not [b for _, b in by if "mallory" in b or "bert" in b]
    page.close()


def test_wrong_passwords_are_slowed_and_counted_and_an_idle_session_ends(
        tmp_path, procs, browser):  # noqa: F811
    router, endpoint = start_router()
    procs.append(router)
    people = hashed_people(tmp_path, anna="anna-secret")
    panel = Panel(tmp_path, browser, endpoint, "--users", str(people), "--operator", "anna",
                  "--idle-logout", "3")
    procs.append(panel)
    late = {}

    def right_password_meanwhile():
        started = time.monotonic()
        late["answer"] = panel.post_login("anna", "anna-secret")
        late["took"] = time.monotonic() - started

    for k in range(1, 6):
        started = time.monotonic()
        if k == 5:  # while the fifth waits: the right password is refused too, at once
            helper = threading.Timer(0.5, right_password_meanwhile)
            helper.start()
        status, headers, body = panel.post_login("anna", f"wrong-{k}")
        took = time.monotonic() - started
        assert status == 401 and "wrong name or password" in body and "Set-Cookie" not in \
            headers
        expected = 0.25 * 2 ** (k - 1)  # hil.cli.hmi.users: 0.25 s, doubled each time
        assert took >= expected - 0.05, f"failure {k} answered after {took:.2f} s"
        panel.process.wait_for(rf"login failed for 'anna' from 127\.0\.0\.1: wrong name or "
                               rf"password \({k} in a row; the next attempt waits "
                               rf"{expected:g} s", 10)
    helper.join(30)
    status, headers, body = late["answer"]
    assert status == 429 and "too many failed logins" in body and "Set-Cookie" not in headers
    assert late["took"] < 3.0  # refused at once, not checked
    panel.process.wait_for(r"login of 'anna' from 127\.0\.0\.1 refused: locked for", 10)

    page = panel.log_in("anna", "anna-secret")
    assert page.text_content("#logins") == "5 failed logins for anna before this one"
    panel.process.wait_for(r"anna logged in from 127\.0\.0\.1 as operator after 5 failed", 10)
    [cookie] = page.context.cookies()
    assert cookie["name"] == f"__Host-hil-hmi-{panel.port}-session" and cookie["path"] == "/"
    assert cookie["httpOnly"] and cookie["sameSite"] == "Strict" and cookie["secure"]
    jar = {"Cookie": f"{cookie['name']}={cookie['value']}"}
    with let_in(panel.port, {}, "wss", ssl=panel.tls, additional_headers=jar):
        pass  # the cookie is the session: a socket with it is let in

    # no activity for 3 s: the session ends, the page is sent to the login
    page.wait_for_url(f"{panel.url}login?why=expired", timeout=15_000)
    panel.process.wait_for(r"session of anna ended: 3 s without activity", 10)
    assert "the session ended" in page.text_content("#login-message")
    with websockets.sync.client.connect(f"wss://127.0.0.1:{panel.port}/ws", ssl=panel.tls,
                                        origin=panel.origin, additional_headers=jar,
                                        open_timeout=30) as ws:
        ws.send(json.dumps({"type": "hello"}))
        assert closed_with(ws) == (4004, "not logged in")  # the ended session's cookie
    page.close()


GUESSERS, ATTACK_S = 200, 30.0
CHECK_LINE = (r"login failed for 'anna' from 127\.0\.0\.1: wrong name or password \((\d+) in a "
              r"row; the next attempt waits ([\d.]+) s; (\d+) passwords checked")


def one_after_another(window_s):
    """How many guesses an attacker gets in ``window_s`` sending each the moment the lock of
    the one before ends (the README's schedule: 0.25 s, doubled each time, at most 30 s;
    the check's own time only makes it fewer)."""
    t, n = 0.0, 0
    while t <= window_s:
        n += 1
        t += min(30.0, 0.25 * 2 ** (n - 1))
    return n


def listen_overflows():
    """The kernel's count of handshakes a full accept queue dropped (all listeners): a client
    of a dropped one retries after 1 s, the signature of a backlog too short for a burst."""
    with open("/proc/net/netstat") as f:
        names, values = [line.split() for line in f if line.startswith("TcpExt:")][:2]
    return int(values[names.index("ListenOverflows")])


def post_login(port, person, password):
    body = urlencode({"user": person, "password": password}).encode()
    return request(port, "/login", {"Origin": f"http://127.0.0.1:{port}",
                                    "Content-Type": "application/x-www-form-urlencoded"},
                   "POST", body)


def test_guesses_sent_at_once_are_checked_no_faster_than_one_after_another(tmp_path, procs):
    """200 guessers for one person, all at once and then each once a second for 30 s (a
    guess arrives within milliseconds of every lapse of the lock); people log in without TLS,
    on loopback. The checks are counted from the server's own lines."""
    router, endpoint = start_router()
    procs.append(router)
    people = hashed_people(tmp_path, anna="anna-secret")
    server = Process(["hmi", "--port", "0", "--connect", endpoint, "--users", str(people),
                      "--operator", "anna"], "hmi")
    procs.append(server)
    port = int(server.wait_for(r"hmi on http://127\.0\.0\.1:(\d+)/ \(people log in", 30)
               .group(1))
    answers, lock, began = [], threading.Lock(), []
    overflows = listen_overflows()
    ready = threading.Barrier(GUESSERS, action=lambda: began.append(time.monotonic()))

    def guesser(n):
        ready.wait(60)
        for k in range(int(ATTACK_S) + 1):
            sent = time.monotonic()
            if sent > began[0] + ATTACK_S:
                return
            try:
                status, _, body = post_login(port, "anna", f"guess-{n}-{k}")
            except OSError as exc:  # no answer within request()'s 30 s: queued, not refused
                status, body = None, str(exc)
            took = time.monotonic() - sent
            with lock:
                answers.append((status, took, body))
            time.sleep(max(0.0, 1.0 - took))  # each guesser once a second

    threads = [threading.Thread(target=guesser, args=(n,), daemon=True)
               for n in range(GUESSERS)]
    for thread in threads:
        thread.start()
    # the right password while the fifth failure's lock (4 s) holds: refused unchecked
    server.wait_for(CHECK_LINE.replace(r"(\d+) in a", "5 in a"), 30)
    status, _, body = post_login(port, "anna", "anna-secret")
    assert status == 429 and "too many failed logins" in body, (status, body)
    for thread in threads:
        thread.join(ATTACK_S + 60)
    assert not any(thread.is_alive() for thread in threads)

    checks = [re.search(CHECK_LINE, line) for line in list(server.lines)]
    checks = [m for m in checks if m]
    counted = int(checks[-1].group(3))
    assert [int(m.group(1)) for m in checks] == list(range(1, counted + 1))  # none left out
    allowed = one_after_another(ATTACK_S)
    statuses = Counter(status for status, _, _ in answers)
    late = sorted(took for status, took, _ in answers if status == 429)
    print(f"{len(answers)} guesses in {ATTACK_S:g} s: {counted} checked (one after another "
          f"allows {allowed}), {statuses[429]} answered 429, in at most {late[-1]:.3f} s "
          f"(median {late[len(late) // 2]:.3f} s); the kernel's accept queues overflowed "
          f"{listen_overflows() - overflows} times meanwhile (any listener)")
    assert allowed - 1 <= counted <= allowed, counted
    assert statuses[401] == counted and statuses[429] == len(answers) - counted, statuses
    assert late[-1] < 1.0  # refused at once, never queued

    # the last failure's answer came when its lock ended: the right password is let in now
    status, headers, body = post_login(port, "anna", "anna-secret")
    assert status == 303 and headers["Location"].startswith("/#session="), (status, body)
    assert "Set-Cookie" not in headers  # without TLS: no cookie, the fragment
    server.wait_for(rf"anna logged in from 127\.0\.0\.1 as operator after {counted} failed", 10)
    session = headers["Location"].split("=", 1)[1]
    with let_in(port, {"session": session}) as ws:
        ws.send(json.dumps({"type": "command", "station": STATION, "text": "jog off"}))
        assert json.loads(ws.recv(timeout=10))["type"] == "sent"


# --- bounded -----------------------------------------------------------------------------

FLOOD = """
window.closedWith = null;
ws.addEventListener("close", (e) => { window.closedWith = [e.code, e.reason]; });
for (let i = 0; i < 2000; i++) {
  ws.send(JSON.stringify({type: "command", station: "STATION", text: "jog off"}));
}
""".replace("STATION", STATION)


def test_a_page_flooding_commands_is_closed_with_a_reason_and_the_run_goes_on(
        tmp_path, procs, browser):  # noqa: F811
    run = bridge(tmp_path, *SIMULATED)
    procs.append(run)
    endpoint = telemetry_endpoint(run)
    watcher = Events(endpoint, STATION)
    procs.append(watcher)
    server, url = hmi(endpoint)
    procs.append(server)
    page = open_page(browser, url)
    wait_js(page, "document.getElementById('phase').textContent !== '-'", 30)
    page.evaluate(FLOOD)
    wait_js(page, "window.closedWith !== null", 20)
    code, reason = page.evaluate("window.closedWith")
    assert code == 1008 and reason == "more than 20 commands a second (40 at once): closed " \
                                      "by the HMI", (code, reason)
    passed = int(server.wait_for(r"closed the page of anyone from 127\.0\.0\.1: more than 20 "
                                 r"commands a second \((\d+) passed\)", 10).group(1))
    assert 40 <= passed < 100  # the burst, and what trickled in meanwhile; not 2000
    wait_live(page)  # the page is let in again

    assert run.wait(150 + MARGIN_S) == 0, "\n".join(run.lines[-10:])  # the run completed
    wait_until(lambda: watcher.of("summary"), 10, "the summary")
    seen = [text for _, text in watcher.commands_on(COMMAND_KEY)]
    assert seen == ["jog off"] * passed
    _, records = read_journal(tmp_path / "run" / "journal.jsonl")
    journaled = [(c, b) for r in records for c, b in zip(r["cmd"], r.get("by", []),
                                                         strict=True)]
    assert journaled == [("jog off", "anyone")] * passed
    stats = watcher.of("stats")[-1]
    assert stats["commands_dropped"] == 0 and stats["commands_rejected"] == 0
    page.close()


TOKEN_PER_S, TOKEN_BURST = 40, 80
"""The README's budget of one credential's pages together (a page's own: 20, 40 at once)."""
PACED_S, FLOOD_S = 8.0, 3.0


def command(text):
    return json.dumps({"type": "command", "station": STATION, "text": text})


def test_pages_of_one_token_together_reach_the_station_at_the_tokens_rate(tmp_path, procs):
    """32 pages of one token, raw sockets each let in by its hello: one holds a jog beside a
    page at its own limit, never refused; then 31 others each send just under their own
    limit while the jog is held; then they send as fast as they can, each opened again as
    soon as it is closed for its flood. What reaches the command key is counted by a Zenoh
    subscriber of the test's own."""
    router, endpoint = start_router()
    procs.append(router)
    watcher = Events(endpoint)
    procs.append(watcher)
    server, url = hmi(endpoint)
    procs.append(server)
    _, port, token = re.search(TOKEN_URL, f"hmi on {url} ").groups()
    port = int(port)
    on_key = lambda: len(watcher.commands_on(COMMAND_KEY))  # noqa: E731

    def paced(ws, per_s, until, replies):
        """Send ``resume`` ``per_s`` a second until ``until``, keeping each reply."""
        begun = time.monotonic()
        for n in range(int(per_s * 60)):
            if time.monotonic() >= until:
                return
            ws.send(command("resume"))
            replies.append(json.loads(ws.recv(timeout=10)))
            time.sleep(max(0.0, begun + (n + 1) / per_s - time.monotonic()))

    # a held jog (every 100 ms) beside another page just under its own limit: never refused
    with let_in(port, {"token": token}) as jogger:
        jogs, beside = [], []
        with let_in(port, {"token": token}) as busy:
            other = threading.Thread(target=paced, args=(busy, 19, time.monotonic() + 3,
                                                         beside))
            other.start()
            for _ in range(30):
                jogger.send(command("jog x+"))
                jogs.append(json.loads(jogger.recv(timeout=10)))
                time.sleep(0.1)
            other.join(30)
        assert {r["type"] for r in jogs + beside} == {"sent"}, [
            r for r in jogs + beside if r["type"] != "sent"]
        wait_until(lambda: on_key() == len(jogs + beside), 10, "every command sent, on the key")

        # 31 pages more, each just under its own limit, the jog still held: 32 pages
        before, replies = on_key(), [[] for _ in range(31)]
        started = time.monotonic()
        pages = contextlib.ExitStack()
        threads = [threading.Thread(target=paced, daemon=True, args=(
            pages.enter_context(let_in(port, {"token": token})), 19, started + PACED_S,
            replies[n])) for n in range(31)]
        for thread in threads:
            thread.start()
        held = []
        while time.monotonic() < started + PACED_S:
            jogger.send(command("jog x+"))
            held.append(json.loads(jogger.recv(timeout=10)))
            time.sleep(0.1)
        for _ in range(39):  # within its own page's 40 at once: the token's budget spent
            jogger.send(command("resume"))
        drained = [json.loads(jogger.recv(timeout=10)) for _ in range(39)]
        assert drained[-1]["type"] == "refused", drained[-1]  # now, for sure
        jogger.send(command("jog off"))  # released while the budget is spent: still put
        released = json.loads(jogger.recv(timeout=10))
        for thread in threads:
            thread.join(30)
        ended = time.monotonic()
        pages.close()
    time.sleep(QUIET_S)
    reached, took = on_key() - before, ended - started
    sent = sum(len(r) for r in replies) + len(held) + len(drained) + 1
    print(f"32 pages of one token, each just under its own limit: {sent} commands in "
          f"{took:.1f} s, {reached} on the command key ({reached / took:.1f} a second); the "
          f"held jog: {sum(j['type'] == 'sent' for j in held)} of {len(held)} sent")
    assert released == {"type": "sent", "station": STATION, "text": "jog off"}, released
    assert reached <= TOKEN_BURST + TOKEN_PER_S * took + 1, reached  # + the jog off
    assert reached >= 0.8 * TOKEN_PER_S * took  # the token's rate, no less
    assert sent > 10 * TOKEN_PER_S * took
    over = "more than 40 commands a second from the token's pages together: not sent"
    assert any(j.get("why") == over for j in held), held  # the token's budget, not the page's
    server.wait_for(r"refused 'resume' from the page of the token at 127\.0\.0\.1: more than "
                    r"40 commands a second", 10)

    # 31 pages as fast as they can, each opened again as soon as it is closed for its flood
    before, flooded, stop = on_key(), [0] * 31, threading.Event()

    def flood(n):
        for _ in range(1000):
            if stop.is_set():
                return
            try:
                with let_in(port, {"token": token}, close_timeout=1) as ws:
                    for _ in range(60):  # beyond a page's 40 at once: closed for it
                        ws.send(command("resume"))
                        flooded[n] += 1
                    for _ in range(60):  # its replies, until it is closed (or all came)
                        ws.recv(timeout=10)
            except InvalidStatus:  # 32 open: one closed not yet let go
                time.sleep(0.05)
            except ConnectionClosed:
                pass

    flooders = [threading.Thread(target=flood, args=(n,), daemon=True) for n in range(31)]
    started = time.monotonic()
    for thread in flooders:
        thread.start()
    time.sleep(FLOOD_S)
    stop.set()
    for thread in flooders:
        thread.join(60)
    ended = time.monotonic()
    assert not any(thread.is_alive() for thread in flooders)
    time.sleep(QUIET_S)
    reached, took = on_key() - before, ended - started
    print(f"31 pages of one token as fast as they can: {sum(flooded)} commands in {took:.1f} s,"
          f" {reached} on the command key ({reached / took:.1f} a second)")
    # (a second more: what was sent before the last page closed may be read after it)
    assert reached <= TOKEN_BURST + TOKEN_PER_S * (took + 1.0), reached
    assert sum(flooded) > 10 * TOKEN_PER_S * took


def test_a_jog_never_outlives_its_pages_connection_whoever_ends_it(tmp_path, procs):
    """No page's script to send ``jog off`` (a browser's page sends one as it goes): the
    connection cut under a held jog, or closed by the HMI for a flood of jogs, and the HMI
    lets go for the page at once; the bridge's dead-man (``no refresh within``) never has to."""
    run = bridge(tmp_path, *NO_TUTOR, timeout="150")
    procs.append(run)
    endpoint = telemetry_endpoint(run)
    watcher = Events(endpoint, STATION)
    procs.append(watcher)
    server, url = hmi(endpoint)
    procs.append(server)
    _, port, token = re.search(TOKEN_URL, f"hmi on {url} ").groups()
    jog = json.dumps({"type": "command", "station": STATION, "text": "jog x+"})
    watcher.wait_event(r"^phase DEMO_X", 90)

    def page():
        return let_in(port, {"token": token})

    with page() as ws:  # a held jog, and the connection is cut
        since = watcher.count()
        ws.send(jog)
        watcher.wait_event(r"^jog x\+: the HMI drives x", 10, since)
        ws.socket.shutdown(socket.SHUT_RDWR)
        ended = watcher.wait_event(r"^jog x\+ ended: ", 10, since)
        assert ended["text"] == "jog x+ ended: released", ended
    with page() as ws:  # a flood of jogs: closed by the HMI, the jog let go
        since = watcher.count()
        with pytest.raises(ConnectionClosed) as closed:
            for _ in range(200):
                ws.send(jog)
            while True:
                ws.recv(timeout=10)
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
        ended = watcher.wait_event(r"^jog x\+ ended: ", 10, since)
        assert ended["text"] == "jog x+ ended: released", ended
    watcher.put(COMMAND_KEY, "stop")
    assert run.wait(MARGIN_S) == 1


def rss_kb(pid):
    status = Path(f"/proc/{pid}/status").read_text()
    return int(re.search(r"VmRSS:\s+(\d+) kB", status).group(1))


def test_many_pages_and_pages_that_never_read_keep_the_server_bounded(
        tmp_path, procs, browser):  # noqa: F811
    run = bridge(tmp_path, *NO_TUTOR, timeout="150")  # waits in DEMO_X, publishing 50 Hz
    procs.append(run)
    endpoint = telemetry_endpoint(run)
    server, url = hmi(endpoint)
    procs.append(server)
    _, port, token = re.search(TOKEN_URL, f"hmi on {url} ").groups()
    port = int(port)
    origin = f"http://127.0.0.1:{port}"
    page = open_page(browser, url)
    wait_js(page, "document.getElementById('phase').textContent === 'DEMO_X'", 90)
    before_kb = rss_kb(server.pid)

    readers, received = contextlib.ExitStack(), [0] * 15

    def read(n, ws):
        try:
            for message in ws:
                received[n] += len(message)
        except ConnectionClosed:  # closed at the end
            pass
    for n in range(15):  # with the Chromium page: 16 pages that read
        ws = readers.enter_context(let_in(port, {"token": token}, max_size=None))
        threading.Thread(target=read, args=(n, ws), daemon=True).start()
    silent, opened = [], time.monotonic()
    for _ in range(16):  # 16 that never read
        sock, status = ws_handshake(port, "/ws", origin=origin, rcvbuf=4096)
        assert status == 101
        sock.sendall(masked_text_frame(json.dumps({"type": "hello", "token": token})))
        silent.append(sock)
    with pytest.raises(InvalidStatus) as refused, websockets.sync.client.connect(
            f"ws://127.0.0.1:{port}/ws", origin=origin, open_timeout=30):
        pass  # 32 open: no more
    assert refused.value.response.status_code == 503
    server.wait_for(r"refused GET '/ws' from 127\.0\.0\.1: 32 pages are open already", 10)

    peak_kb = before_kb
    deadline = time.monotonic() + 60
    dropped = re.compile(r"dropped the page of 127\.0\.0\.1: .*not reading.* \((\d+) dropped")
    while time.monotonic() < deadline:
        peak_kb = max(peak_kb, rss_kb(server.pid))
        counts = [int(m.group(1)) for line in list(server.lines)
                  if (m := dropped.search(line))]
        if counts and max(counts) >= 16:
            break
        time.sleep(0.2)
    assert counts and max(counts) == 16, f"dropped: {counts}"
    dropped_after_s = time.monotonic() - opened
    for sock in silent:
        sock.close()
    got = list(received)
    wait_until(lambda: all(r > g for r, g in zip(received, got, strict=True)), 10,
               "every reading page still served after the drops")
    wait_live(page)
    growth_mb = (peak_kb - before_kb) / 1024
    print(f"hmi resident memory: {before_kb / 1024:.1f} MB with one page, peak "
          f"{peak_kb / 1024:.1f} MB with 32 (16 not reading, all 16 dropped after "
          f"{dropped_after_s:.1f} s)")
    assert growth_mb < 30, f"the server grew by {growth_mb:.1f} MB"
    readers.close()
    page.close()
    watcher = Events(endpoint, STATION)
    procs.append(watcher)
    watcher.put(COMMAND_KEY, "stop")
    assert run.wait(MARGIN_S) == 1
