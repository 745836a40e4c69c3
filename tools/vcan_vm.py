"""Run the vcan test suite where the kernel has no SocketCAN: inside a QEMU guest.

``python -m hil_tools.vcan_vm prepare`` installs QEMU (Debian's qemu-system-x86) and fetches
Debian's own kernel (linux-image-amd64, which ships can, can-raw, vcan and the 9p modules) and a
static busybox into ``.cache/vcan-vm`` (``apt-get download`` and ``dpkg-deb -x``: nothing else on
the host changes). ``python -m hil_tools.vcan_vm run [-- COMMAND]`` builds a busybox initramfs,
boots the kernel under software emulation (no KVM here), shares the host's root read-only over 9p
(virtio, ``multidevs=remap``) and a scratch folder read-write, creates vcan0, and runs COMMAND
(default: the vcan suite with the project's virtual environment) in a chroot of the host root.
Everything the guest prints comes out on the serial console, which this command relays; its exit
status is the command's.

Facts this relies on (measured here, see design notes): boot to the first command in about
7-10 s; Python 15-70x slower than on the host; no network device, loopback only.
"""

from __future__ import annotations

import argparse
import gzip
import os
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CACHE = REPO / ".cache" / "vcan-vm"
GUEST_MODULES = ("virtio_pci", "9pnet_virtio", "9p", "vcan", "can_raw", "can_bcm")
DEFAULT_TIMEOUT_S = 900
DEFAULT_COMMAND = ("{python} -m pytest -p no:cacheprovider -p no:hypothesispytest --color=no "
                   "-v -rs tests/vcan")


class VmError(Exception):
    pass


# --- assets ---------------------------------------------------------------------------------

PROGRESS_STEP_PCT = 10.0
"""Download progress is printed every this many percent."""


def progress_lines(status: Iterable[str], what: str) -> Iterator[str]:
    """What to print of apt's machine-readable status (``APT::Status-Fd``: lines
    ``dlstatus:N:PERCENT:TEXT`` while it downloads, ``pmstatus:...`` while it installs):
    one line every ``PROGRESS_STEP_PCT`` percent of each."""
    shown: dict[str, float] = {}
    for line in status:
        kind, _, rest = line.partition(":")
        if kind not in ("dlstatus", "pmstatus"):
            continue
        try:
            percent = float(rest.split(":")[1])
        except (IndexError, ValueError):
            continue
        step = percent // PROGRESS_STEP_PCT * PROGRESS_STEP_PCT
        if step > shown.get(kind, -1.0):
            shown[kind] = step
            doing = "downloading" if kind == "dlstatus" else "installing"
            yield f"vcan-vm: {doing} {what}: {int(percent):3d} %"


def _apt_run(args: list[str], what: str, cwd: str | None = None) -> subprocess.CompletedProcess[
        str]:
    """``apt-get ARGS`` with its progress printed (``progress_lines``); the rest of what it
    says kept for the error message."""
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    process = subprocess.Popen(["apt-get", "-o", "APT::Status-Fd=1", *args], cwd=cwd, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert process.stdout is not None and process.stderr is not None
    for line in progress_lines(process.stdout, what):
        print(line, flush=True)
    stderr = process.stderr.read()
    return subprocess.CompletedProcess(args, process.wait(), "", stderr)


def _apt(*args: str) -> None:
    r = _apt_run(list(args), " ".join(a for a in args if not a.startswith("-")))
    if r.returncode != 0:
        raise VmError(f"apt-get {' '.join(args)} failed:\n{r.stderr[-2000:]}")


def _download(package: str, into: Path) -> None:
    """Extract a Debian package into ``into`` without installing it."""
    with tempfile.TemporaryDirectory() as tmp:
        os.chmod(tmp, 0o755)
        r = _apt_run(["download", "-q", package], package, cwd=tmp)
        if r.returncode != 0:
            _apt("update", "-q")
            r = _apt_run(["download", "-q", package], package, cwd=tmp)
        if r.returncode != 0:
            raise VmError(f"apt-get download {package} failed:\n{r.stderr[-2000:]}")
        for deb in Path(tmp).glob("*.deb"):
            subprocess.run(["dpkg-deb", "-x", str(deb), str(into)], check=True)


def kernel_package() -> str:
    """The versioned package linux-image-amd64 depends on (the kernel itself)."""
    r = subprocess.run(["apt-cache", "depends", "linux-image-amd64"], capture_output=True,
                       text=True)
    match = re.search(r"Depends: (linux-image-[0-9][^\s]*)", r.stdout)
    if not match:
        _apt("update", "-q")
        r = subprocess.run(["apt-cache", "depends", "linux-image-amd64"], capture_output=True,
                           text=True)
        match = re.search(r"Depends: (linux-image-[0-9][^\s]*)", r.stdout)
    if not match:
        raise VmError("apt-cache does not know linux-image-amd64")
    return match.group(1)


def prepare() -> None:
    if shutil.which("qemu-system-x86_64") is None:
        if os.geteuid() != 0:
            raise VmError("qemu-system-x86_64 is missing: install qemu-system-x86 (needs root)")
        _apt("update", "-q")
        _apt("install", "-y", "-q", "--no-install-recommends", "qemu-system-x86")
    if not list((CACHE / "kernel" / "boot").glob("vmlinuz-*")):
        (CACHE / "kernel").mkdir(parents=True, exist_ok=True)
        _download(kernel_package(), CACHE / "kernel")
    if not (CACHE / "busybox" / "bin" / "busybox").exists():
        (CACHE / "busybox").mkdir(parents=True, exist_ok=True)
        _download("busybox-static", CACHE / "busybox")


def kernel() -> tuple[Path, Path]:
    images = sorted((CACHE / "kernel" / "boot").glob("vmlinuz-*"))
    if not images:
        raise VmError(f"no kernel in {CACHE}: run `python -m hil_tools.vcan_vm prepare`")
    version = images[-1].name.removeprefix("vmlinuz-")
    return images[-1], CACHE / "kernel" / "lib" / "modules" / version


# --- the initramfs ---------------------------------------------------------------------------

def module_order(modules_dir: Path, wanted: tuple[str, ...]) -> list[Path]:
    """The .ko files for ``wanted`` and their dependencies, dependencies first.

    The package ships no modules.dep (depmod runs at install time), so the ``depends=`` field of
    each module's .modinfo section is read directly.
    """
    by_name = {p.name.removesuffix(".ko").replace("-", "_"): p
               for p in modules_dir.rglob("*.ko")}
    order: list[Path] = []
    seen: set[str] = set()

    def visit(name: str) -> None:
        if name in seen:
            return
        seen.add(name)
        path = by_name.get(name)
        if path is None:
            return  # built into the kernel
        info = path.read_bytes()
        match = re.search(rb"depends=([^\0]*)\0", info)
        for dep in (match.group(1).decode().split(",") if match else []):
            if dep:
                visit(dep.replace("-", "_"))
        order.append(path)

    for name in wanted:
        visit(name)
    return order


INIT = r"""#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in $(cat /lib/modules/order); do insmod /lib/modules/$m || echo "insmod $m failed"; done
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=262144 hostroot /host
mount -t proc proc /host/proc
mount -t sysfs sys /host/sys
mount -t devtmpfs dev /host/dev
mkdir -p /host/dev/shm /host/dev/pts /host/dev/vm
mount -t tmpfs shm /host/dev/shm
mkdir -p /host/dev/shm/tmp
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 scratch /host/dev/vm
ip link set lo up
chroot /host /bin/sh -c "ip link add dev vcan0 type vcan && ip link set up vcan0"
echo "vcan-vm: booted in $(cut -d' ' -f1 /proc/uptime) s, $(nproc) cpus"
chroot /host /bin/sh -c ". /dev/vm/env; cd \"\$VM_CWD\" && sh /dev/vm/command"
echo $? > /host/dev/vm/rc
sync
poweroff -f
"""


def cpio_newc(entries: list[tuple[str, int, bytes]]) -> bytes:
    """An initramfs archive: (path, mode, data) entries in the "newc" format."""
    out = bytearray()
    for ino, (name, mode, data) in enumerate([*entries, ("TRAILER!!!", 0, b"")], start=1):
        encoded = name.encode() + b"\0"
        fields = [ino, mode, 0, 0, 1, 0, len(data), 0, 0, 0, 0, len(encoded), 0]
        out += b"070701" + b"".join(f"{v:08x}".encode() for v in fields) + encoded
        out += b"\0" * (-len(out) % 4) + data
        out += b"\0" * (-len(out) % 4)
    return bytes(out)


def build_initramfs(target: Path) -> None:
    _, modules_dir = kernel()
    busybox = (CACHE / "busybox" / "bin" / "busybox").read_bytes()
    directory, executable, regular = 0o040755, 0o100755, 0o100644
    entries = [(d, directory, b"") for d in ("bin", "dev", "proc", "sys", "host", "lib",
                                             "lib/modules", "tmp")]
    entries += [("bin/busybox", executable, busybox), ("init", executable, INIT.encode())]
    order = module_order(modules_dir, GUEST_MODULES)
    for path in order:
        entries.append((f"lib/modules/{path.name}", regular, path.read_bytes()))
    entries.append(("lib/modules/order", regular,
                    "\n".join(p.name for p in order).encode() + b"\n"))
    target.write_bytes(gzip.compress(cpio_newc(entries), compresslevel=1))


# --- running ---------------------------------------------------------------------------------

def run(command: str, timeout_s: float, cwd: Path = REPO) -> int:
    image, _ = kernel()
    qemu = shutil.which("qemu-system-x86_64")
    if qemu is None:
        raise VmError("qemu-system-x86_64 is missing: run `python -m hil_tools.vcan_vm prepare`")
    with tempfile.TemporaryDirectory(prefix="vcan-vm-") as tmp:
        scratch = Path(tmp)
        os.chmod(scratch, 0o777)
        initrd = scratch / "initrd.gz"
        build_initramfs(initrd)
        # the host's root is read-only in the guest (its /tmp too, which may hold the
        # repository): writable scratch is a tmpfs at /dev/shm
        env = {"VM_CWD": str(cwd), "PYTHONDONTWRITEBYTECODE": "1", "PYTHONUNBUFFERED": "1",
               "TMPDIR": "/dev/shm/tmp", "MPLCONFIGDIR": "/dev/shm/tmp/mpl",
               "HOME": "/dev/shm/tmp", "HIL_IN_VCAN_VM": "1",
               "PATH": "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"}
        (scratch / "env").write_text("".join(f"export {k}={shlex.quote(v)}\n"
                                             for k, v in env.items()))
        (scratch / "command").write_text(command + "\n")
        args = [qemu, "-accel", "tcg,thread=multi", "-cpu", "max", "-smp", "2", "-m", "2048",
                "-kernel", str(image), "-initrd", str(initrd),
                "-append", "console=ttyS0 panic=-1 quiet loglevel=3",
                "-nographic", "-no-reboot", "-nic", "none",
                "-virtfs", "local,path=/,mount_tag=hostroot,security_model=none,readonly=on,"
                           "multidevs=remap",
                "-virtfs", f"local,path={scratch},mount_tag=scratch,security_model=none,"
                           "multidevs=remap"]
        started = time.monotonic()
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        assert proc.stdout is not None
        try:
            for raw in proc.stdout:
                sys.stdout.write(raw.decode("utf-8", "replace").replace("\r", ""))
                sys.stdout.flush()
                if time.monotonic() - started > timeout_s:
                    proc.kill()
                    raise VmError(f"the guest did not finish within {timeout_s:g} s")
            proc.wait(30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        rc_file = scratch / "rc"
        if not rc_file.exists():
            raise VmError(f"the guest stopped without running the command (qemu exit "
                          f"{proc.returncode})")
        print(f"vcan-vm: guest finished in {time.monotonic() - started:.0f} s", flush=True)
        return int(rc_file.read_text().strip() or "1")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hil_tools.vcan_vm", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="action", required=True)
    sub.add_parser("prepare", help="install QEMU, fetch the kernel and busybox")
    r = sub.add_parser("run", help="boot the guest and run a command (default: tests/vcan)")
    r.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S)
    r.add_argument("command", nargs=argparse.REMAINDER,
                   help="after --: the command to run in the repository (shell syntax)")
    args = parser.parse_args(argv)
    try:
        if args.action == "prepare":
            prepare()
            print(f"vcan-vm: ready in {CACHE}")
            return 0
        words = args.command[1:] if args.command[:1] == ["--"] else args.command
        command = " ".join(words) if words else DEFAULT_COMMAND.format(
            python=shlex.quote(sys.executable))
        return run(command, args.timeout)
    except VmError as exc:
        print(f"vcan-vm: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
