"""The boat's instruments through their real protocols, each side its own process: the
simulated instrument (`sonarnav instruments simulate`, pseudo-terminals and loopback
sockets) and the adapter or driver service over a real Zenoh router. Garbage, bad
checksums, a lost fix, silence, a pulled cable, a flight controller that goes quiet, is
disarmed or in the wrong mode: each is refused or waited out with a log line and a
counter, nothing crashes, neutral is commanded, and everything resumes."""

import re
import signal
import time

import pytest

from conftest import Listener, free_port, put, status_of, wait_alive, wait_status
from helpers import udp_port
from sonarnav.schemas import messages as m

pytestmark = pytest.mark.integration


def simulate(cluster, *args):
    return cluster.spawn("instruments", ["instruments", "simulate", "--duration", "120", *args])


def wait_log(cluster, name, pattern, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if re.search(pattern, cluster.log(name)):
            return
        time.sleep(0.05)
    raise AssertionError(f"{pattern!r} not in {name}'s log:\n{cluster.log(name)[-2000:]}")


def received(cluster):
    """What the simulated thrusters were told, in order: [(left, right), ...]."""
    return [(int(a), int(b)) for a, b in re.findall(r"received (\d+) (\d+)", cluster.log("instruments"))]


def test_gps_over_a_serial_port_survives_garbage_a_lost_fix_and_a_pulled_cable(cluster, tmp_path):
    dev = str(tmp_path / "gps")
    simulate(cluster, "--gps", f"nmea-serial:{dev}", "--fault", "garbage@2-3", "--fault", "bad-checksum@3-4",
             "--fault", "gps-no-fix@4-5", "--fault", "unplug@6-8", "--fault", "scrambled@9-12")
    wait_log(cluster, "instruments", "simulating")
    cluster.start_service("gps", {"source": "nmea", "link": {"kind": "serial", "device": dev, "baud": 9600},
                                  "silence_warning_s": 1.0})
    with cluster.session() as s:
        fixes = Listener(s, "sensors/gps/fix")
        wait_alive(s, {"gps"})
        fixes.wait_for(lambda f: True)
        wait_log(cluster, "instruments", r"faults at [\d.]+ s: unplug")
        wait_log(cluster, "gps", "open again after")
        n = len(fixes.all())
        fixes.wait_for(lambda f: len(fixes.all()) >= n + 3)  # fixes again after the cable is back
        st = wait_status(s, "gps", lambda st: st.detail.get("link_opens", 0) >= 2)
        # then noise, as a receiver at another baud rate sends: said, and waited out
        wait_log(cluster, "gps", r"not valid NMEA: check the baud rate \(9600 configured\)")
        n = len(fixes.all())
        fixes.wait_for(lambda f: len(fixes.all()) > n, timeout=15)
        assert cluster.procs["gps"].poll() is None
    d = st.detail
    assert d["checksum_errors"] >= 1 and d["garbage_bytes"] >= 1 and d["malformed"] >= 1
    assert d["refused_no_fix"] >= 1 and d["link_failures"] >= 1
    assert 2.0 <= d["last_reconnect_s"] <= 3.5  # lost -> open again: the 2 s unplugged, then at most 1 s of backoff
    f = fixes.all()[-1][1]
    assert (f.fix_quality, f.satellites, f.hdop) == (1, 10, 0.9) and 0 <= f.age_s < 0.5
    assert f.latitude_deg == pytest.approx(43.2965, abs=1e-4)
    log = cluster.log("gps")
    assert "refused (no_fix" in log and "lost serial" in log


def test_gpsd_reports_and_a_gpsd_that_goes_away(cluster):
    port = free_port()
    simulate(cluster, "--gps", f"gpsd:127.0.0.1:{port}", "--fault", "unplug@4-6", "--fault", "gps-no-fix@8-9")
    wait_log(cluster, "instruments", "simulating")
    cluster.start_service("gps", {"source": "gpsd", "link": {"kind": "tcp", "connect": f"127.0.0.1:{port}"}})
    with cluster.session() as s:
        fixes = Listener(s, "sensors/gps/fix")
        wait_alive(s, {"gps"})
        _, f = fixes.wait_for(lambda f: True)
        assert (f.fix_mode, f.fix_quality, f.satellites, f.hdop) == (3, 1, 10, 0.9)
        wait_log(cluster, "instruments", r"faults at [\d.]+ s: gps-no-fix")
        st = wait_status(s, "gps", lambda st: st.detail.get("refused_no_fix", 0) >= 1 and
                         st.detail.get("link_opens", 0) >= 2)
        n = len(fixes.all())
        fixes.wait_for(lambda f: len(fixes.all()) > n)
    assert "the server closed the connection" in cluster.log("gps") or "lost tcp" in cluster.log("gps")
    assert st.detail["sentences"] > 0


def test_heading_hdg_over_udp_silence_and_noise(cluster):
    port = udp_port()
    simulate(cluster, "--heading", f"nmea-udp:127.0.0.1:{port}", "--heading-sentence", "HDG",
             "--fault", "heading-silent@3-5.5", "--fault", "scrambled@6-8.5")
    wait_log(cluster, "instruments", "simulating")
    cluster.start_service("heading", {"link": {"kind": "udp", "listen": f"127.0.0.1:{port}"}})
    with cluster.session() as s:
        headings = Listener(s, "sensors/ahrs/heading")
        wait_alive(s, {"heading"})
        _, h = headings.wait_for(lambda h: True)
        # the hull lies at 0 deg true; HDG says 1.5 deg magnetic with 1.5 W of variation
        assert h.heading_rad == pytest.approx(0.0, abs=1e-3)
        wait_log(cluster, "heading", r"no heading for")
        wait_log(cluster, "heading", r"heading back")
        wait_log(cluster, "heading", r"not valid NMEA: is it NMEA\?")
        n = len(headings.all())
        headings.wait_for(lambda h: len(headings.all()) > n + 3)
        st = status_of(s, "heading")
    assert st.detail["garbage_bytes"] > 100
    assert cluster.procs["heading"].poll() is None


def guidance_commands(s, stop_after_s: float, surge=22, head=10):
    """A guidance stream at 10 Hz, as the guidance service sends it."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < stop_after_s:
        put(s, "control/guidance", m.GuidanceCommand(stamp_s=time.time(), surge_ref=surge, head_ref=head,
                                                     state="tracking"))
        time.sleep(0.1)


def test_maestro_neutral_first_driving_a_pulled_cable_and_neutral_at_stop(cluster, tmp_path):
    dev = str(tmp_path / "maestro")
    simulate(cluster, "--maestro", dev, "--fault", "unplug@5-7")
    wait_log(cluster, "instruments", "simulating")
    cluster.start_service("actuator", {"driver": "maestro",
                                       "maestro": {"link": {"kind": "serial", "device": dev, "baud": 115200}}})
    with cluster.session() as s:
        thrust = Listener(s, "control/thrust")
        wait_alive(s, {"actuator"})
        guidance_commands(s, 2.0)
        wait_log(cluster, "instruments", r"faults at [\d.]+ s: unplug")
        guidance_commands(s, 1.0)  # while the cable is out
        wait_log(cluster, "instruments", r"faults at [\d.]+ s: none")
        wait_log(cluster, "actuator", "open again after")
        guidance_commands(s, 2.0)
        st = status_of(s, "actuator")
        cluster.procs["actuator"].send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        cluster.procs["actuator"].wait(timeout=2.0)
        assert time.monotonic() - t0 < 2.0
    got = received(cluster)
    # neutral as soon as the port opens, then the commands (eq. 13-14: 22, 10 -> 179, 159)
    assert got[0] == (128, 128) and (179, 159) in got
    replug = cluster.log("instruments").split("faults at")[2]  # what came after the cable was back
    after = [(int(a), int(b)) for a, b in re.findall(r"received (\d+) (\d+)", replug)]
    assert after[0] == (128, 128) and (179, 159) in after[1:]  # neutral first on the new port, then driving
    assert after[-1] == (128, 128)  # and neutral when the service stopped
    reasons = {msg.neutral_reason for _, msg in thrust.all()}
    assert "driver_link_down" in reasons and "" in reasons
    assert st.detail["link_opens"] >= 2 and st.detail["last_reconnect_s"] <= 3.5


def test_mavlink_flight_controller_quiet_disarmed_wrong_mode(cluster):
    port = udp_port()
    simulate(cluster, "--autopilot", f"127.0.0.1:{port}", "--fault", "autopilot-silent@5-9",
             "--fault", "disarm@11-12.5", "--fault", "mode-manual@14-15.5")
    wait_log(cluster, "instruments", "simulating")
    cluster.start_service("actuator", {"driver": "mavlink", "refresh_hz": 10.0,
                                       "mavlink": {"url": f"udpin:127.0.0.1:{port}"}})
    with cluster.session() as s:
        thrust = Listener(s, "control/thrust")
        fixes = Listener(s, "sensors/gps/fix")
        headings = Listener(s, "sensors/ahrs/heading")
        wait_alive(s, {"actuator"})
        t0 = time.monotonic()
        while "mode-manual" not in cluster.log("instruments") and time.monotonic() - t0 < 40:
            guidance_commands(s, 0.5)
        guidance_commands(s, 3.0)  # past the fault, commanding again
        st = status_of(s, "actuator")
    reasons = [msg.neutral_reason for _, msg in thrust.all()]
    for reason in ("driver_link_lost", "driver_disarmed", "driver_mode_manual"):
        assert reason in reasons, reasons
    assert reasons[-1] == ""  # commanding again at the end
    got = received(cluster)
    assert (179, 159) in got  # the autopilot followed speed and yaw-rate targets (mapped back to thrust)
    # quiet companion -> the autopilot's own 3 s timeout stopped it; it drove again after
    i = got.index((128, 128), got.index((179, 159)))
    assert (179, 159) in got[i:]
    _, fix = fixes.wait_for(lambda f: True)
    assert fix.latitude_deg == pytest.approx(43.2965, abs=1e-4) and fix.fix_quality == 1 and fix.satellites == 10
    assert headings.all() and st.detail["heartbeats"] > 5 and st.detail["last_reconnect_s"] >= 3.0
    log = cluster.log("actuator")
    assert "no heartbeat from the flight controller" in log and "heard again" in log
    assert "disarmed" in log and "in MANUAL, not GUIDED" in log


def test_gps_nmea_over_udp_and_a_gnss_compass_on_the_same_stream(cluster):
    """NMEA over UDP (a receiver on the boat's network), with HDT on the same stream
    published as the heading (`heading = true`: a GNSS compass)."""
    port = udp_port()
    simulate(cluster, "--gps", f"nmea-udp:127.0.0.1:{port}", "--heading", f"nmea-udp:127.0.0.1:{port}",
             "--heading-sentence", "THS")
    wait_log(cluster, "instruments", "simulating")
    cluster.start_service("gps", {"source": "nmea", "heading": True,
                                  "link": {"kind": "udp", "listen": f"127.0.0.1:{port}"}})
    with cluster.session() as s:
        fixes = Listener(s, "sensors/gps/fix")
        headings = Listener(s, "sensors/ahrs/heading")
        wait_alive(s, {"gps"})
        _, f = fixes.wait_for(lambda f: True)
        _, h = headings.wait_for(lambda h: True)
        st = status_of(s, "gps")
    assert f.fix_quality == 1 and f.latitude_deg == pytest.approx(43.2965, abs=1e-4)
    assert h.heading_rad == pytest.approx(0.0, abs=1e-3)
    assert st.detail["checksum_errors"] == 0 and st.detail["ignored"] == 0
