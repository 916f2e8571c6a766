"""Online mode over UDP (paper B, Sec. II: "if communication between the single modules becomes
necessary, e.g. when using an external Vicon system, UDP is used").

A capture process sends MMM frames, a mapping process turns them into robot postures and sends
those on to the robot. Each datagram is one frame::

    magic "MMMF" (4 bytes) | sequence number (uint32) | timestamp (float64, s) |
    value count n (uint16) | n float64 values                                  (little endian)

UDP may drop, duplicate or reorder datagrams. The receiver keeps only frames newer than the last
one it delivered: a frame whose sequence number is not above the last is counted ``late`` (or
``duplicates``) and dropped (a real-time consumer wants the newest posture, not an old one), and
every skipped sequence number is counted ``lost``. Malformed datagrams are counted ``malformed``.

Sockets are bound to and send to the loopback interface only (127.0.0.1): this module is for
processes on one machine (as the tests run it); every loop is bounded and every wait has a
timeout.
"""

from __future__ import annotations

import ipaddress
import socket
import struct
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np


MAGIC = b"MMMF"
_HEADER = struct.Struct("<4sIdH")
MAX_VALUES = (65507 - _HEADER.size) // 8
"""Most values one datagram can carry."""
LOOPBACK = "127.0.0.1"


class Packet(NamedTuple):
    """One frame on the wire."""

    seq: int
    timestamp: float
    values: np.ndarray


class StreamStats(NamedTuple):
    """What a :class:`UdpReceiver` has seen."""

    received: int
    """Frames delivered (in increasing sequence order)."""
    lost: int
    """Sequence numbers skipped (never delivered)."""
    late: int
    """Frames dropped because a newer one had been delivered."""
    duplicates: int
    """Frames dropped because the same sequence number had been delivered."""
    malformed: int
    """Datagrams that were not frames."""


def encode_packet(seq: int, timestamp: float, values) -> bytes:
    """The datagram of one frame (see the module docstring)."""
    v = np.asarray(values, dtype="<f8").ravel()
    if v.size > MAX_VALUES:
        raise ValueError(f"a frame carries at most {MAX_VALUES} values, got {v.size}")
    if not (0 <= int(seq) < 2**32):
        raise ValueError(f"sequence number must fit in uint32, got {seq}")
    return _HEADER.pack(MAGIC, int(seq), float(timestamp), v.size) + v.tobytes()


def decode_packet(data: bytes) -> Packet:
    """Parse a datagram; ValueError for anything that is not a well-formed frame."""
    if len(data) < _HEADER.size:
        raise ValueError(f"datagram of {len(data)} bytes is shorter than the {_HEADER.size}-byte header")
    magic, seq, stamp, n = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ValueError(f"bad magic {magic!r}, expected {MAGIC!r}")
    if len(data) != _HEADER.size + 8 * n:
        raise ValueError(f"datagram has {len(data)} bytes, header announces {n} values ({_HEADER.size + 8 * n})")
    return Packet(seq, stamp, np.frombuffer(data, dtype="<f8", offset=_HEADER.size).copy())


def _loopback(host: str) -> str:
    if host == "localhost":
        return LOOPBACK
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok or ipaddress.ip_address(host).version != 4:
        raise ValueError(f"only the IPv4 loopback interface is allowed (127.0.0.1), got {host!r}")
    return host


class UdpSender:
    """Sends frames with increasing sequence numbers to a loopback port."""

    def __init__(self, port: int, host: str = LOOPBACK):
        if not (isinstance(port, int) and 0 < port < 65536):
            raise ValueError(f"port must be 1..65535, got {port!r}")
        self.address = (_loopback(host), port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.next_seq = 0

    def send(self, values, timestamp: float | None = None, *, seq: int | None = None) -> int:
        """Send one frame; returns its sequence number (``seq`` overrides the counter)."""
        s = self.next_seq if seq is None else int(seq)
        stamp = time.monotonic() if timestamp is None else float(timestamp)
        self._sock.sendto(encode_packet(s, stamp, values), self.address)
        self.next_seq = s + 1
        return s

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class UdpReceiver:
    """Receives frames on a loopback port, keeping only newer ones (module docstring).

    Args:
        port: port to bind (0: pick a free one, see :attr:`port`).
        host: loopback address.
        timeout: default seconds :meth:`receive` waits.
        buffer_bytes: requested socket receive buffer.
    """

    def __init__(self, port: int = 0, host: str = LOOPBACK, *, timeout: float = 0.5,
                 buffer_bytes: int = 1 << 20):  # fmt: skip
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(buffer_bytes))
        self._sock.bind((_loopback(host), int(port)))
        self.timeout = float(timeout)
        self._last: int | None = None
        self._counts = dict(received=0, lost=0, late=0, duplicates=0, malformed=0)

    @property
    def port(self) -> int:
        return self._sock.getsockname()[1]

    def stats(self) -> StreamStats:
        return StreamStats(**self._counts)

    def receive(self, timeout: float | None = None) -> Packet | None:
        """The next frame newer than the last delivered one, or None after ``timeout`` seconds."""
        deadline = time.monotonic() + (self.timeout if timeout is None else float(timeout))
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._sock.settimeout(left)
            try:
                data, _ = self._sock.recvfrom(65536)
            except TimeoutError:
                return None
            try:
                pkt = decode_packet(data)
            except ValueError:
                self._counts["malformed"] += 1
                continue
            if self._last is not None and pkt.seq <= self._last:
                self._counts["duplicates" if pkt.seq == self._last else "late"] += 1
                continue
            if self._last is not None:
                self._counts["lost"] += pkt.seq - self._last - 1
            elif pkt.seq > 0:
                self._counts["lost"] += pkt.seq
            self._last = pkt.seq
            self._counts["received"] += 1
            return pkt

    def receive_many(self, count: int, timeout: float | None = None) -> list[Packet]:
        """Up to ``count`` frames; stops early when none arrives for ``timeout`` seconds."""
        out = []
        for _ in range(int(count)):
            pkt = self.receive(timeout)
            if pkt is None:
                break
            out.append(pkt)
        return out

    def close(self) -> None:
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def relay(receiver: UdpReceiver, fn: Callable[[np.ndarray], np.ndarray], sender: UdpSender, *,
          max_frames: int, timeout: float = 0.5) -> StreamStats:  # fmt: skip
    """The mapping process: receive frames, map each with ``fn``, send the result on.

    The outgoing frame keeps the incoming timestamp. Stops after ``max_frames`` frames or when none
    arrives for ``timeout`` seconds.

    Returns:
        The receiver's statistics.
    """
    for _ in range(int(max_frames)):
        pkt = receiver.receive(timeout)
        if pkt is None:
            break
        sender.send(np.asarray(fn(pkt.values)), pkt.timestamp)
    return receiver.stats()
