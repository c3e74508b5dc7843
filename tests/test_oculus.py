"""The Oculus M-series protocol (services/sonar/oculus.py) and its links over loopback TCP and
UDP: the simulated head and the client the boat runs, as the sonar service uses them."""

import dataclasses
import math
import socket
import time

import numpy as np
import pytest

from helpers import RecordingBus
from sonarnav.schemas import messages as m
from sonarnav.services.sonar import oculus
from sonarnav.services.sonar.core import SonarParams
from sonarnav.services.sonar.oculus_link import OculusLink
from sonarnav.services.sonar.service import Sonar, SonarServiceParams
from sonarnav.tools.running.sim import free_port

BEARINGS = np.radians(np.linspace(-65.0, 65.0, 256))  # an M750d's 130 degrees


def ping(version=2, bits=8, gains=False, n_ranges=400):
    rng = np.random.default_rng(version * 10 + bits)
    image = rng.integers(0, 256, (n_ranges, 256)).astype(np.uint8)
    if bits == 16:
        image = image.astype(np.uint16) * 257
    return oculus.PingResult(oculus.Fire(version=version, range_m=20.0), 41, image, BEARINGS, 0.05, 1491.5,
                             gains=np.linspace(1.0, 2.0, n_ranges) if gains else None)


@pytest.mark.parametrize("version", [1, 2])
@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("gains", [False, True])
def test_a_ping_result_reads_back_as_written(version, bits, gains):
    r = ping(version, bits, gains)
    data = oculus.encode_ping_result(r)
    fixed = oculus.RESULT2_SIZE if version == 2 else oculus.RESULT1_SIZE
    assert len(data) == fixed + 2 * 256 + 400 * (256 * bits // 8 + (4 if gains else 0))
    back = oculus.decode_ping_result(data)
    assert back.version == version and back.ping_id == 41 and back.fire.range_m == 20.0
    assert back.image.dtype == r.image.dtype and (back.image == r.image).all()
    assert np.abs(back.bearings_rad - BEARINGS).max() < math.radians(0.005)  # 0.01 degree steps
    assert back.range_resolution_m == 0.05 and back.speed_of_sound_m_s == 1491.5
    assert (back.gains is not None) == gains
    image = oculus.sonar_image(back)  # sonarnav's beams x bins, 8 bits
    assert image.shape == (256, 400) and image.dtype == np.uint8
    assert (image == (r.image.T >> 8 if bits == 16 else r.image.T)).all()


def corrupt(data: bytes, offset: int, fmt: str, value) -> bytes:
    import struct

    out = bytearray(data)
    struct.pack_into(fmt, out, offset, value)
    return bytes(out)


def test_every_header_is_checked():
    good = oculus.encode_ping_result(ping())
    meta = oculus.FIRE2_SIZE  # where SimplePingResult2's own fields start
    n_ranges_at = meta + 4 + 4 + 8 * 8 + 1 + 8
    cases = {
        "not an Oculus message": corrupt(good, 0, "<H", 0x1234),
        "not a SimplePingResult": corrupt(good, 6, "<H", 0x15),
        "only 0, 1, 2 are known": corrupt(good, 8, "<H", 3),
        "payloadSize": good[:-10],
        "dataSize 2 (24-bit": corrupt(good, meta + 4 + 4 + 8 * 8, "<B", 2),
        "imageSize": corrupt(good, n_ranges_at, "<H", 399),
        "beams x": corrupt(good, n_ranges_at + 2, "<H", 0),
        "rangeResolution": corrupt(good, meta + 4 + 4 + 8 * 8 + 1, "<d", -0.05),
        "speedOfSoundUsed": corrupt(good, meta + 4 + 4 + 8 * 6, "<d", 900.0),
        "do not increase": corrupt(good, oculus.RESULT2_SIZE + 2, "<h", -9000),
        "beyond +-90": corrupt(good, oculus.RESULT2_SIZE + 2 * 255, "<h", 9500),
        "shorter than": good[:10],
    }
    for says, data in cases.items():
        with pytest.raises(oculus.OculusError, match=says.replace("(", r"\(").replace("+", r"\+")):
            oculus.decode_ping_result(data)


def test_fire_and_status_messages():
    fire = oculus.Fire(range_m=12.5, gain_percent=70.0, master_mode=1, flags=oculus.FLAG_16_BIT)
    for version in (1, 2):
        back = oculus.decode_fire(oculus.encode_fire(dataclasses.replace(fire, version=version)))
        assert back == dataclasses.replace(fire, version=version)
    with pytest.raises(oculus.OculusError, match="bytes"):
        oculus.decode_fire(oculus.encode_fire(fire)[:-1])
    status = oculus.Status(device_id=77, part_number=1032, ip_address="169.254.10.2")
    data = oculus.encode_status(status)
    assert len(data) == oculus.STATUS_SIZE == 142 and oculus.decode_status(data) == status
    with pytest.raises(oculus.OculusError, match="142"):
        oculus.decode_status(data + b"\0")


def test_the_stream_is_cut_into_messages_and_garbage_skipped():
    a, b = oculus.encode_ping_result(ping(1)), oculus.encode_ping_result(ping(2, 16))
    stream = b"noise" + a + b"\x53\x4f\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff" + b
    framer = oculus.Framer()
    out = []
    for i in range(0, len(stream), 1000):  # as TCP delivers it, in pieces
        out += framer.feed(stream[i:i + 1000])
    assert out == [a, b] and framer.skipped_bytes == 5 + 16  # the noise, and a header claiming 4 GB


def wait_for(condition, timeout=5.0, step=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if step:
            step()
        if condition():
            return True
        time.sleep(0.01)
    return False


def truth(t):
    return m.Truth(stamp_s=t, x_m=0.0, y_m=0.0, heading_rad=0.0, surge_m_s=0.0, yaw_rate_rad_s=0.0,
                   vehicle_radius_m=0.5, obstacles=[m.TruthObstacle(x_m=1.0, y_m=10.0, radius_m=0.5)])


@pytest.mark.parametrize("bits", [8, 16])
def test_the_simulated_head_and_the_client_over_loopback(bits):
    """The client finds the head by its status broadcast, connects, asks for pings, and
    publishes what the head rendered, sample for sample (16 bits scaled back to 8)."""
    tcp, udp = free_port(), free_port("udp")
    sonar = SonarParams(model="clean")
    head_bus, client_bus = RecordingBus(), RecordingBus()
    head = Sonar(SonarServiceParams(sonar=sonar, oculus=OculusLink(serve=f"127.0.0.1:{tcp}",
                                                                   status_to=f"127.0.0.1:{udp}")), head_bus)
    # the status broadcast carries the host, not the port: a real head listens on 52100
    client = Sonar(SonarServiceParams(source="oculus", oculus=OculusLink(
        address="auto", bits=bits, status_listen=f"127.0.0.1:{udp}", tcp_port=tcp)), client_bus)
    try:
        assert wait_for(lambda: client.source.oculus_client.connected, step=lambda: (head.poll(0.0), client.iterate(0.0)))
        assert client.source.oculus_client.statuses >= 1 and client.source.oculus_client.head == ("127.0.0.1", tcp)
        assert wait_for(lambda: head.source.oculus_head.fire is not None, step=lambda: (head.poll(0.0), client.iterate(0.0)))
        for k in range(3):
            head.on_message("sim/truth", truth(0.1 * k), 0.1 * k)
            head.iterate(0.1 * k)
        assert wait_for(lambda: len(client_bus.sent) == 3, step=lambda: (head.poll(0.0), client.iterate(1.0)))
        for (_, sent), (_, got) in zip(head_bus.sent, client_bus.sent):
            assert got.ping_number == sent.ping_number
            assert (got.intensities == sent.intensities).all()
            assert np.abs(got.beam_angles_rad - sent.beam_angles_rad).max() < math.radians(0.006)
            assert got.range_resolution_m == sent.range_resolution_m
        assert client.detail()["rejected_oculus"] == 0 and head.source.oculus_head.fire.flags & oculus.FLAG_16_BIT == \
            (oculus.FLAG_16_BIT if bits == 16 else 0)
    finally:
        head.shutdown(0.0)
        client.shutdown(0.0)


def test_a_bad_message_is_counted_and_skipped_and_a_lost_link_comes_back():
    """A fake head on loopback: a corrupt message among good ones, then the connection drops;
    the client counts the bad one, publishes the good ones, and reconnects."""
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.settimeout(5.0)
    bus = RecordingBus()
    client = Sonar(SonarServiceParams(source="oculus", oculus=OculusLink(
        address=f"127.0.0.1:{server.getsockname()[1]}")), bus)
    try:
        client.iterate(0.0)
        conn, _ = server.accept()
        conn.settimeout(5.0)
        fire = oculus.decode_fire(conn.recv(4096))
        assert fire.range_m == 30.0 and fire.flags & oculus.FLAG_SIMPLE_RETURN
        good = oculus.encode_ping_result(ping())
        bad = corrupt(good, oculus.FIRE2_SIZE + 4 + 4 + 8 * 6, "<d", 900.0)  # a speed of sound no water has
        conn.sendall(good + bad + good)
        assert wait_for(lambda: len(bus.sent) == 2, step=lambda: client.iterate(1.0))
        assert client.detail()["rejected_oculus"] == 1
        conn.close()
        assert wait_for(lambda: not client.source.oculus_client.connected, step=lambda: client.iterate(1.0))
        server.setblocking(False)
        again = []

        def accept():
            client.iterate(2.0)
            try:
                again.append(server.accept()[0])
            except BlockingIOError:
                pass

        assert wait_for(lambda: again and client.source.oculus_client.connected, step=accept)  # within a retry period
        again[0].close()
        assert client.detail()["oculus_connections"] == 2
    finally:
        client.shutdown(0.0)
        server.close()
