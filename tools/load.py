"""A busy machine on purpose: ``python -m hil_tools.load [--processes 2] [--seconds 900]``.

Keeps ``--processes`` CPU-bound processes spinning for at most ``--seconds`` (each one stops by
itself at the end, also when this parent is killed), so that the suite and the benchmarks can
be run beside it: a user's machine is never idle. Prints one line when it starts and one when
it ends; Ctrl-C or SIGTERM end it early.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import signal
import sys
import time


def spin(until: float) -> None:
    """Busy until the monotonic clock reaches ``until`` (checked every 100,000 additions)."""
    n = 0
    while time.monotonic() < until:
        for _ in range(100_000):
            n += 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil_tools.load", description=__doc__)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=900.0)
    args = parser.parse_args(argv)
    if not 1 <= args.processes <= 64 or not 0 < args.seconds <= 24 * 3600:
        parser.error("--processes 1..64 and --seconds up to a day")
    until = time.monotonic() + args.seconds
    workers = [multiprocessing.Process(target=spin, args=(until,), daemon=True)
               for _ in range(args.processes)]
    for w in workers:
        w.start()
    print(f"load: {args.processes} busy processes for {args.seconds:g} s "
          f"(pids {', '.join(str(w.pid) for w in workers)})", flush=True)

    def stop(*_: object) -> None:
        for w in workers:
            if w.pid is not None:
                os.kill(w.pid, signal.SIGTERM)

    def terminate(*_: object) -> None:
        stop()
        sys.exit(143)

    signal.signal(signal.SIGTERM, terminate)
    try:
        for w in workers:
            w.join(args.seconds + 5)
    except KeyboardInterrupt:
        stop()
        return 130
    print("load: done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
