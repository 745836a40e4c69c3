"""Integration tests start real processes; none of them may outlive the test session.

Every process the tests start (and everything those start) inherits ``HIL_TEST_SESSION`` in
its environment. At the end of the session any such process still alive is a leak: it is
killed and the session fails, naming it.
"""

import contextlib
import os
import signal
import time
import uuid
from pathlib import Path

import pytest

MARK = "HIL_TEST_SESSION"


def marked_processes(mark: str) -> list[tuple[int, str]]:
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            environ = (entry / "environ").read_bytes()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if f"{MARK}={mark}".encode() in environ.split(b"\0"):
            found.append((int(entry.name), cmdline.strip()))
    return found


@pytest.fixture(scope="session", autouse=True)
def no_process_left_behind():
    mark = os.environ.setdefault(MARK, uuid.uuid4().hex)
    yield
    deadline = time.monotonic() + 10.0
    left = marked_processes(mark)
    while left and time.monotonic() < deadline:  # children on their way out after SIGTERM
        time.sleep(0.2)
        left = marked_processes(mark)
    for pid, _ in left:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    assert not left, f"processes left behind by the tests: {left}"


WANTS_DEFAULT_RUN = pytest.StashKey[bool]()


def pytest_collection_modifyitems(config, items):
    """Start the default run only if a selected test looks at it: a test of a module that
    says ``LOOKS_AT_DEFAULT_RUN = "its fixture's name"`` and asks for that fixture."""
    config.stash[WANTS_DEFAULT_RUN] = any(
        getattr(getattr(item, "module", None), "LOOKS_AT_DEFAULT_RUN", None)
        in getattr(item, "fixturenames", ()) for item in items)


@pytest.fixture(scope="session", autouse=True)
def default_run(request, tmp_path_factory, no_process_left_behind):
    """The default profile's run, started with the session where a selected test needs it
    (``integration.default_run``)."""
    if not request.config.stash.get(WANTS_DEFAULT_RUN, False):
        yield None
        return
    from integration.default_run import DefaultRun

    run = DefaultRun(tmp_path_factory.mktemp("default-run"))
    yield run
    run.close()


@pytest.fixture
def procs():
    """What a test started (processes, clients): stopped or closed after it, last first."""
    started = []
    yield started
    for p in reversed(started):
        if hasattr(p, "stop"):
            p.stop()
        else:
            p.close()
