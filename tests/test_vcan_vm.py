"""The QEMU harness's own pieces: the initramfs archive and the module load order."""

import gzip

from hil_tools.vcan_vm import INIT, cpio_newc, module_order


def parse_newc(data: bytes):
    """An independent reader of the "newc" cpio format (as the kernel unpacks it)."""
    entries, pos = [], 0
    while True:
        assert data[pos:pos + 6] == b"070701"
        fields = [int(data[pos + 6 + 8 * i: pos + 14 + 8 * i], 16) for i in range(13)]
        mode, size, namesize = fields[1], fields[6], fields[11]
        pos += 110
        name = data[pos:pos + namesize - 1].decode()
        pos += namesize
        pos += -pos % 4
        body = data[pos:pos + size]
        pos += size
        pos += -pos % 4
        if name == "TRAILER!!!":
            return entries
        entries.append((name, mode, body))


def test_cpio_round_trip():
    entries = [("bin", 0o040755, b""), ("bin/tool", 0o100755, b"#!x\n" * 3),
               ("odd", 0o100644, b"a")]
    assert parse_newc(cpio_newc(entries)) == entries
    assert parse_newc(gzip.decompress(gzip.compress(cpio_newc(entries)))) == entries


def test_module_order_puts_dependencies_first(tmp_path):
    def ko(path, depends):
        f = tmp_path / path
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(b"\x7fELF junk\0license=GPL\0depends=" + depends.encode() + b"\0name=x\0")

    ko("net/can/can.ko", "")
    ko("net/can/can-raw.ko", "can")
    ko("drivers/net/can/vcan.ko", "can-dev")
    ko("drivers/net/can/dev/can-dev.ko", "")
    ko("fs/9p/9p.ko", "9pnet,netfs")
    ko("net/9p/9pnet.ko", "")
    ko("fs/netfs/netfs.ko", "")
    order = [p.name for p in module_order(tmp_path, ("vcan", "can_raw", "9p", "virtio_pci"))]
    assert order.index("can-dev.ko") < order.index("vcan.ko")
    assert order.index("can.ko") < order.index("can-raw.ko")
    assert order.index("9pnet.ko") < order.index("9p.ko") > order.index("netfs.ko")
    assert len(order) == len(set(order)) == 7  # virtio_pci: built in, nothing to load


def test_init_creates_vcan0_and_reports_the_exit_status():
    assert "ip link add dev vcan0 type vcan" in INIT
    assert "echo $? > /host/dev/vm/rc" in INIT
    assert "poweroff -f" in INIT


def test_apt_status_becomes_a_progress_line_every_ten_percent():
    from hil_tools.vcan_vm import progress_lines

    status = ["dlstatus:1:0.0000:Retrieving file 1 of 1", "Get:1 http://deb.debian.org x [68 MB]",
              *(f"dlstatus:1:{p:.4f}:Retrieving file 1 of 1" for p in (3.2, 9.9, 10.0, 12.5,
                                                                        57.1, 99.9, 100.0)),
              "dlstatus:1:garbage", "pmstatus:qemu:50.0000:Installing", "W: unsandboxed"]
    lines = list(progress_lines(status, "linux-image-6.1"))
    assert lines == ["vcan-vm: downloading linux-image-6.1:   0 %",
                     "vcan-vm: downloading linux-image-6.1:  10 %",
                     "vcan-vm: downloading linux-image-6.1:  57 %",
                     "vcan-vm: downloading linux-image-6.1:  99 %",
                     "vcan-vm: downloading linux-image-6.1: 100 %",
                     "vcan-vm: installing linux-image-6.1:  50 %"]
