"""A half-open PLC for the tests, in a process of its own: it accepts every connection and never
answers. Prints ``listening on 127.0.0.1:PORT``, then ``connection N`` for each accepted one.
Ends after ``--seconds`` (default 60) or on SIGTERM."""

import argparse
import socket
import time

parser = argparse.ArgumentParser()
parser.add_argument("--seconds", type=float, default=60.0)
args = parser.parse_args()
listener = socket.create_server(("127.0.0.1", 0))
listener.settimeout(0.2)
print(f"listening on 127.0.0.1:{listener.getsockname()[1]}", flush=True)
held = []
end = time.monotonic() + args.seconds
while time.monotonic() < end:
    try:
        conn, _ = listener.accept()
    except TimeoutError:
        continue
    held.append(conn)  # read nothing, answer nothing, close nothing
    print(f"connection {len(held)}", flush=True)
