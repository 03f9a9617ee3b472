"""The udp backend's packets (harness/include/heli_io.h) in Python, for tests.

A client (:class:`Client`) to talk to ``heli_plant_server`` directly, and a
fake plant server (:class:`FakeServer`, a thread) whose replies a test can
corrupt, to check what ``heli_rig`` accepts.
"""

from __future__ import annotations

import re
import socket
import struct
import threading
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAGIC, VERSION, SIZE = 0x494C4548, 1, 32
HELLO, SAMPLE, VOLTS, BYE, COUNTS = 1, 2, 3, 4, 5


def layout_hash32() -> int:
    """``HELI_LAYOUT_HASH32`` of ``generated/heli_layout.h``."""
    m = re.search(r"#define HELI_LAYOUT_HASH32 (0x[0-9a-fA-F]+)u", (ROOT / "generated" / "heli_layout.h").read_text())
    assert m, "HELI_LAYOUT_HASH32 not found"
    return int(m.group(1), 16)


LAYOUT = layout_hash32()


def packet(ptype: int, seq: int, payload: bytes = b"") -> bytes:
    """One 32-byte packet."""
    return struct.pack("<IHHII", MAGIC, VERSION, ptype, seq, LAYOUT) + payload.ljust(16, b"\0")


def hello(seq: int, period: float, substeps: int) -> bytes:
    return packet(HELLO, seq, struct.pack("<dII", period, substeps, 0))


def sample(seq: int, k: int) -> bytes:
    return packet(SAMPLE, seq, struct.pack("<q", k))


def volts(seq: int, p: float, y: float) -> bytes:
    return packet(VOLTS, seq, struct.pack("<dd", p, y))


def bye(seq: int) -> bytes:
    return packet(BYE, seq)


def counts(seq: int, cp: int, cy: int, k: int) -> bytes:
    return packet(COUNTS, seq, struct.pack("<iiq", cp, cy, k))


def parse(data: bytes) -> tuple[int, int, bytes]:
    """(type, seq, payload) of a packet; asserts the header."""
    assert len(data) == SIZE
    magic, version, ptype, seq, lay = struct.unpack("<IHHII", data[:16])
    assert (magic, version, lay) == (MAGIC, VERSION, LAYOUT)
    return ptype, seq, data[16:]


def parse_counts(data: bytes) -> tuple[int, int, int, int]:
    """(seq, count_p, count_y, k) of a COUNTS packet."""
    ptype, seq, pl = parse(data)
    assert ptype == COUNTS
    cp, cy, k = struct.unpack("<iiq", pl)
    return seq, cp, cy, k


class Client:
    """A UDP socket on 127.0.0.1 talking to a plant server (a test's own "rig")."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.addr = ("127.0.0.1", port)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def recv(self, timeout: float) -> bytes | None:
        """The next packet, or None after timeout seconds."""
        self.sock.settimeout(timeout)
        try:
            return self.sock.recv(64)
        except TimeoutError:
            return None

    def close(self) -> None:
        self.sock.close()


class FakeServer(threading.Thread):
    """A plant server that answers HELLO and SAMPLE with constant counts.

    ``reply_k(kind, k)`` gives the sample index a reply carries (kind "hello"
    or "sample", k the requested one: 0 for HELLO); the default is honest.
    Records the last VOLTS received. Stop with :meth:`stop`.
    """

    def __init__(self, count_p: int, count_y: int, reply_k: Callable[[str, int], int] | None = None) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.cp, self.cy = count_p, count_y
        self.reply_k = reply_k or (lambda kind, k: k)
        self.last_volts: tuple[float, float] | None = None
        self.volts_packets = 0
        self.hellos = 0
        self.samples = 0
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            try:
                data, addr = self.sock.recvfrom(64)
            except TimeoutError:
                continue
            ptype, seq, pl = parse(data)
            if ptype == HELLO:
                self.hellos += 1
                self.sock.sendto(counts(seq, self.cp, self.cy, self.reply_k("hello", 0)), addr)
            elif ptype == SAMPLE:
                self.samples += 1
                (k,) = struct.unpack("<q", pl[:8])
                self.sock.sendto(counts(seq, self.cp, self.cy, self.reply_k("sample", k)), addr)
            elif ptype == VOLTS:
                self.last_volts = struct.unpack("<dd", pl)
                self.volts_packets += 1

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=10)
        self.sock.close()
