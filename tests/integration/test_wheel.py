"""``pip install .`` (not editable) into a fresh virtual environment works, and from another
folder the installed ``hil`` runs the process, the emulator and the paper; the wheel's top-level
import names are this project's own (the repository's devices/ and tools/ install as
hil_devices and hil_tools)."""

import select
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel")
    v = base / "V"
    subprocess.run([sys.executable, "-m", "venv", str(v)], check=True, timeout=120)
    r = subprocess.run([str(v / "bin" / "pip"), "install", "--quiet", str(ROOT)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    elsewhere = base / "elsewhere"
    elsewhere.mkdir()
    return v, elsewhere


def site_packages(v):
    return next((v / "lib").glob("python3*/site-packages"))


def test_the_top_level_names_are_the_projects_own(venv):
    v, _ = venv
    dist = next(site_packages(v).glob("ipan_hil-*.dist-info"))
    names = {line.split("/", 1)[0].split(",", 1)[0] for line in
             (dist / "RECORD").read_text().splitlines()}
    top = {n for n in names if not n.endswith((".dist-info", ".pth")) and n != "..."}
    top = {n for n in top if not n.startswith("../")}
    assert {"hil", "hil_devices", "hil_tools"} <= top
    assert not {"tools", "devices", "profiles", "tests"} & top, top


def test_the_installed_hil_runs_the_virtual_process(venv):
    v, elsewhere = venv
    r = subprocess.run([str(v / "bin" / "hil"), "run", "--virtual", "--no-plots", "--quiet",
                        "--out", str(elsewhere / "D")], capture_output=True, text=True,
                       timeout=300, cwd=elsewhere)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (elsewhere / "D" / "journal.jsonl").stat().st_size > 0


def test_the_installed_emulator_listens(venv):
    v, elsewhere = venv
    p = subprocess.Popen([str(v / "bin" / "hil"), "emulate", "s7", "--port", "0"],
                         stdout=subprocess.PIPE, text=True, cwd=elsewhere)
    try:
        ready, _, _ = select.select([p.stdout], [], [], 30)  # bounded wait for the first line
        assert ready, "the installed emulator printed nothing within 30 s"
        assert p.stdout.readline().startswith("listening on 127.0.0.1:")
    finally:
        p.kill()
        p.wait(10)


def test_the_installed_paper_reproduction(venv):
    v, elsewhere = venv
    r = subprocess.run([str(v / "bin" / "hil"), "paper", "--out", str(elsewhere / "P")],
                       capture_output=True, text=True, timeout=300, cwd=elsewhere)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Table 2: 50 of 50 printed values reproduced" in r.stdout
