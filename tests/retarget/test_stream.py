"""UDP streaming on loopback: order, loss and late-packet accounting, the relay, bad input."""

import socket
import threading

import numpy as np
import pytest

from retarget import UdpReceiver, UdpSender, decode_packet, encode_packet, relay


def test_packet_round_trip_and_malformed():
    v = np.linspace(-1, 1, 24)
    p = decode_packet(encode_packet(7, 1.25, v))
    assert p.seq == 7 and p.timestamp == 1.25
    np.testing.assert_array_equal(p.values, v)
    with pytest.raises(ValueError, match="magic"):
        decode_packet(b"XXXX" + encode_packet(1, 0.0, v)[4:])
    with pytest.raises(ValueError, match="announces"):
        decode_packet(encode_packet(1, 0.0, v)[:-8])


def test_thousand_frames_in_order_over_loopback():
    with UdpReceiver(timeout=2.0) as rx, UdpSender(rx.port) as tx:
        got = []
        t = threading.Thread(target=lambda: got.extend(rx.receive_many(1000, timeout=2.0)))
        t.start()
        for k in range(1000):
            tx.send(np.full(24, float(k)), timestamp=k / 100.0)
        t.join(timeout=20.0)
        assert not t.is_alive()
        assert [p.seq for p in got] == list(range(1000))
        assert all(p.values[0] == p.seq for p in got)
        s = rx.stats()
        assert (s.received, s.lost, s.late, s.duplicates) == (1000, 0, 0, 0)


def test_loss_late_and_duplicate_packets_are_reported():
    with UdpReceiver(timeout=0.5) as rx, UdpSender(rx.port) as tx:
        order = [0, 1, 2, 5, 3, 6, 6, 9]  # 3, 4 skipped then 3 late; 6 twice; 7, 8 lost
        for s in order:
            tx.send([float(s)], seq=s)
        got = rx.receive_many(20, timeout=0.5)
        assert [p.seq for p in got] == [0, 1, 2, 5, 6, 9]
        s = rx.stats()
        assert s.received == 6 and s.lost == 4 and s.late == 1 and s.duplicates == 1
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.sendto(b"garbage", ("127.0.0.1", rx.port))
        raw.close()
        assert rx.receive(0.3) is None and rx.stats().malformed == 1


def test_relay_maps_frames_between_processes_ports():
    with UdpReceiver(timeout=1.0) as capture_in, UdpReceiver(timeout=1.0) as robot_in, \
            UdpSender(capture_in.port) as capture, UdpSender(robot_in.port) as to_robot:  # fmt: skip
        for k in range(50):
            capture.send([k, 2.0 * k], timestamp=float(k))
        stats = relay(capture_in, lambda v: v[::-1] + 1, to_robot, max_frames=100, timeout=0.3)
        assert stats.received == 50 and stats.lost == 0
        out = robot_in.receive_many(100, timeout=0.3)
        assert [p.timestamp for p in out] == [float(k) for k in range(50)]
        np.testing.assert_array_equal(out[7].values, [15.0, 8.0])


def test_only_loopback_is_allowed():
    with pytest.raises(ValueError, match="loopback"):
        UdpSender(9999, host="10.0.0.1")
    with pytest.raises(ValueError, match="loopback"):
        UdpReceiver(host="0.0.0.0")
    with pytest.raises(ValueError, match="port"):
        UdpSender(0)
