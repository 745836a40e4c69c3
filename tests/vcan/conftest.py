"""The vcan suite: real SocketCAN. Runs where vcan0 exists (`python -m hil_tools.vcan_vm run` boots a
QEMU guest that has it); everywhere else every test here is skipped, saying why."""

from pathlib import Path

import pytest

VCAN = Path("/sys/class/net/vcan0")


def pytest_collection_modifyitems(config, items):
    if VCAN.exists():
        return
    skip = pytest.mark.skip(reason="no vcan0 on this kernel (no SocketCAN here): "
                                   "`python -m hil_tools.vcan_vm run` runs this suite in a QEMU guest")
    for item in items:
        if "tests/vcan/" in str(item.fspath):
            item.add_marker(skip)
