"""Real processes over a real Zenoh router: shutdown on SIGTERM, liveliness on SIGKILL,
the actuator's failsafe, and malformed payloads."""

import os
import signal
import time

import numpy as np
import pytest
import zenoh

from conftest import VEHICLE, Listener, free_port, put, wait_alive, wait_status
from sonarnav.schemas import encode
from sonarnav.schemas import keys as K
from sonarnav.schemas import messages as m
from sonarnav.services.shell.registry import SERVICES

pytestmark = pytest.mark.integration


def test_every_service_runs_at_its_priority_and_stops_on_sigterm_within_2s(cluster):
    own = {"monitor": {"recording_path": str(cluster.tmp / "m.rrd")},
           # the instrument adapters with no instrument there: a device not plugged in, a port on loopback
           "gps": {"link": {"kind": "serial", "device": str(cluster.tmp / "no-gps")}},
           "heading": {"link": {"kind": "udp", "listen": f"127.0.0.1:{free_port()}"}}}
    for name in SERVICES:
        cluster.start_service(name, own.get(name))
    with cluster.session() as s:
        wait_alive(s, set(SERVICES))
    ours = os.getpriority(os.PRIO_PROCESS, 0)
    for name in SERVICES:  # the monitor only records: under load the services that steer go first
        assert os.getpriority(os.PRIO_PROCESS, cluster.procs[name].pid) == ours + (10 if name == "monitor" else 0)
    for name in SERVICES:
        p = cluster.procs[name]
        t0 = time.monotonic()
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=5)
        took = time.monotonic() - t0
        assert took < 2.0, f"{name} took {took:.2f} s to stop"
        assert p.returncode == 0, f"{name} exited with {p.returncode}:\n{cluster.log(name)}"
        assert "stopped" in cluster.log(name)


def test_a_monitor_far_behind_still_stops_within_2s(cluster):
    """It records every frame (a queue, not latest-only): a backlog of seconds of work must
    not hold up a SIGTERM. What it can, it flushes; then it goes."""
    from sonarnav.services.sonar.core import SonarParams, render_ping

    cluster.start_service("monitor", {"recording_path": str(cluster.tmp / "m.rrd")})
    sp = SonarParams()
    image = render_ping(sp, np.zeros(2), 0.0, [(0.0, 10.0, 0.5)], np.random.default_rng(1))
    with cluster.session() as s:
        wait_alive(s, {"monitor"})
        # BLOCK: a dropped ping would be no backlog at all (a busy machine drops by default)
        pub = s.declare_publisher(K.key(VEHICLE, "sensors/sonar/ping"), congestion_control=zenoh.CongestionControl.BLOCK)
        for i in range(1500):  # each costs a scan conversion and a JPEG: seconds of work
            pub.put(encode(m.SonarPing(stamp_s=float(i), ping_number=i, intensities=image,
                                       beam_angles_rad=sp.beam_angles_rad, range_resolution_m=sp.range_resolution_m,
                                       sound_speed_m_s=sp.sound_speed_m_s)))
        # every ping in its queue before the signal: a backlog of seconds
        wait_status(s, "monitor", lambda st: st.received.get("sensors/sonar/ping", 0) >= 1500, timeout=60.0)
    p = cluster.procs["monitor"]
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    p.wait(timeout=10)
    took = time.monotonic() - t0
    log = cluster.log("monitor")
    assert took < 2.0 and p.returncode == 0, f"took {took:.2f} s, exit {p.returncode}:\n{log[-1500:]}"
    assert "not processed" in log  # it was behind, and said so
    assert (cluster.tmp / "m.rrd").stat().st_size > 0


def feed_guidance(s, t, goal=(0.0, 20.0)):
    put(s, "mission/current", m.Mission(mission_id="itest", start_m=(0.0, 0.0), goal_m=goal))
    put(s, "nav/pose", m.PoseEstimate(stamp_s=t, x_m=0.0, y_m=1.0, heading_rad=0.0, source="gps"))
    put(s, "sensors/ahrs/heading", m.Heading(stamp_s=t, heading_rad=0.0))


def test_sigkill_is_seen_and_the_actuator_goes_neutral(cluster):
    cluster.start_service("guidance")
    cluster.start_service("actuator")
    with cluster.session() as s:
        wait_alive(s, {"guidance", "actuator"})
        thrust = Listener(s, "control/thrust")
        commands = Listener(s, "control/guidance")
        gone = []
        s.liveliness().declare_subscriber("sonarnav/itest/alive/guidance",
                                          lambda sample: gone.append(time.monotonic())
                                          if str(sample.kind).endswith("DELETE") else None)
        path = m.Path(stamp_s=time.time(), ping_number=1, plan_id=1, path_found=True,
                      sonar_path_px=np.zeros((0, 2), "<i4"), waypoints_world_m=np.array([[2.0, 5.0], [0.0, 20.0]]))
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            feed_guidance(s, time.time())
            put(s, "planning/path", path)
            time.sleep(0.05)
            if any(not msg.neutral_reason for _, msg in thrust.all()):
                break
        _, driving = thrust.wait_for(lambda msg: not msg.neutral_reason)
        assert driving.left > driving.right  # waypoint to starboard: a starboard turn (eq. 13-14)

        killed_at = time.monotonic()
        cluster.procs["guidance"].send_signal(signal.SIGKILL)
        cluster.procs["guidance"].wait()
        for _ in range(20):  # the inputs keep coming; only guidance is gone
            feed_guidance(s, time.time())
            time.sleep(0.05)
        assert gone and gone[0] - killed_at < 1.0, "liveliness did not report the killed service"
        last_command = max(t for t, _ in commands.all())
        neutral = [(t, msg) for t, msg in thrust.all() if t > last_command and msg.neutral_reason == "stale"]
        assert neutral, "no neutral thrust after the command stream stopped"
        assert (neutral[0][1].left, neutral[0][1].right) == (128, 128)
        delay = neutral[0][0] - last_command
        assert delay <= 0.5 + 0.1, f"neutral after {delay:.3f} s (timeout 0.5 s, refresh 0.05 s)"
        assert not [msg for t, msg in thrust.all() if t > neutral[0][0] and not msg.neutral_reason]


def test_malformed_payloads_are_counted_and_the_service_keeps_running(cluster):
    cluster.start_service("planner")
    with cluster.session() as s:
        wait_alive(s, {"planner"})
        status = Listener(s, "status/planner")
        for payload in (b"\x00garbage", b"", b"\x81\xa4type\xa9Obstacles"):
            s.put("sonarnav/itest/perception/obstacles", payload)
        s.put("sonarnav/itest/mission/current", b"\x80")  # an empty map: every field missing
        _, st = status.wait_for(lambda msg: sum(msg.rejected.values()) >= 4)
        assert st.rejected == {"perception/obstacles": 3, "mission/current": 1}
        assert st.last_error.startswith(("perception/obstacles: Obstacles.", "mission/current: Mission."))
        # and it still works: a mission, a pose and an obstacle frame give a plan
        paths = Listener(s, "planning/path")
        deadline = time.monotonic() + 10
        while not paths.all() and time.monotonic() < deadline:
            t = time.time()
            put(s, "mission/current", m.Mission(mission_id="x", start_m=(0.0, 0.0), goal_m=(0.0, 20.0)))
            put(s, "nav/pose", m.PoseEstimate(stamp_s=t, x_m=0.0, y_m=0.0, heading_rad=0.0, source="gps"))
            put(s, "perception/obstacles", m.Obstacles(stamp_s=t, ping_number=1, obstacles=[m.Obstacle(
                shape="circle", center_m=(0.0, 10.0), semi_axes_m=(0.5, 0.5), protection_semi_axes_m=(3.5, 3.5))]))
            time.sleep(0.1)
        _, path = paths.wait_for(lambda msg: True, timeout=1)
        assert path.path_found and len(path.waypoints_world_m) > 10
    assert cluster.procs["planner"].poll() is None
    assert "rejected a payload" in cluster.log("planner")


def test_mission_commands_stop_resume_and_refuse(cluster):
    """The shore's commands through the mission service: stop is honoured by guidance at
    once, resume sets it going again, and a malformed command is answered and changes
    nothing."""
    cluster.start_service("mission", {"start_active": True, "plan": {"goal_m": [0.0, 20.0]}})
    cluster.start_service("guidance")
    with cluster.session() as s:
        wait_alive(s, {"mission", "guidance"})
        acks = Listener(s, "mission/ack")
        commands = Listener(s, "control/guidance")
        path = m.Path(stamp_s=time.time(), ping_number=1, plan_id=1, path_found=True,
                      sonar_path_px=np.zeros((0, 2), "<i4"), waypoints_world_m=np.array([[0.0, 5.0], [0.0, 20.0]]))

        def feed():
            t = time.time()
            put(s, "nav/pose", m.PoseEstimate(stamp_s=t, x_m=0.0, y_m=1.0, heading_rad=0.0, source="gps"))
            put(s, "sensors/ahrs/heading", m.Heading(stamp_s=t, heading_rad=0.0))
            put(s, "planning/path", path)

        def state_after(t0):
            # the state guidance settles in; "waiting" until the mission service's next
            # publication (once a second) reaches a guidance that subscribed after its first
            deadline = time.monotonic() + 5
            late = []
            while time.monotonic() < deadline:
                feed()
                time.sleep(0.05)
                late = [msg.state for t, msg in commands.all() if t > t0 + 0.3]
                if late and late[-1] != "waiting":
                    return late[-1]
            return late[-1] if late else None

        assert state_after(time.monotonic()) == "tracking"
        put(s, "mission/command", m.MissionCommand(command_id="stop-1", command="stop"))
        _, ack = acks.wait_for(lambda a: a.command_id == "stop-1")
        assert ack.accepted
        assert state_after(time.monotonic()) == "stopped"
        s.put("sonarnav/itest/mission/command", b"\x83\xa4type\xaeMissionCommand\xa1v\x01\xa7command\xa4warp")
        _, bad = acks.wait_for(lambda a: not a.accepted)
        assert bad.command_id == "" and "malformed" in bad.reason and "command" in bad.reason
        assert state_after(time.monotonic()) == "stopped"  # nothing changed
        put(s, "mission/command", m.MissionCommand(command_id="go-1", command="resume"))
        acks.wait_for(lambda a: a.command_id == "go-1" and a.accepted)
        assert state_after(time.monotonic()) == "tracking"


def test_monitor_sends_jpeg_fans_for_the_shore(cluster):
    import cv2

    cluster.start_service("monitor", {"recording_path": str(cluster.tmp / "boat.rrd"), "fan_telemetry_hz": 5.0,
                                      "wall_clock_stamps": True})
    with cluster.session() as s:
        wait_alive(s, {"monitor"})
        fans = Listener(s, "telemetry/sonar/fan")
        for i in range(30):
            put(s, "sensors/sonar/ping", m.SonarPing(
                stamp_s=time.time(), ping_number=i, intensities=np.full((120, 500), 90, np.uint8),
                beam_angles_rad=np.linspace(-1.04, 1.04, 120).astype("<f4"), range_resolution_m=0.06,
                sound_speed_m_s=1500.0))
            time.sleep(0.05)
        time.sleep(0.5)
        got = fans.all()
    assert 5 <= len(got) <= 12  # 1.5 s of pings at 20 Hz, sent on at 5 Hz
    img = cv2.imdecode(np.frombuffer(got[0][1].jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (500, 866) and len(got[0][1].jpeg) < 60_000


def listening_ports(pids: set[int]) -> set[tuple[str, int]]:
    """(address, port) of every TCP/UDP socket these processes listen on, from /proc."""
    inodes = {}
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes[link[8:-1]] = pid
        except OSError:
            pass
    found = set()
    for table, listen_state in (("tcp", "0A"), ("tcp6", "0A"), ("udp", "07"), ("udp6", "07")):
        for line in open(f"/proc/net/{table}").read().splitlines()[1:]:
            parts = line.split()
            if parts[3] == listen_state and parts[9] in inodes:
                addr, port = parts[1].split(":")
                if len(addr) == 8:
                    ip = ".".join(str(int(addr[i:i + 2], 16)) for i in (6, 4, 2, 0))
                else:
                    ip = "::" if set(addr) == {"0"} else addr
                found.add((ip, int(port, 16)))
    return found


def test_nothing_listens_beyond_what_the_config_names(cluster):
    """Services are clients: only the router listens, and only where it is told."""
    names = ["segmentation", "planner", "guidance", "actuator", "estimator", "monitor", "mission"]
    for name in names:
        params = {"recording_path": str(cluster.tmp / "m.rrd")} if name == "monitor" else None
        cluster.start_service(name, params)
    with cluster.session() as s:
        wait_alive(s, set(names))
    router_port = int(cluster.endpoint.rsplit(":", 1)[1])
    assert listening_ports({cluster.procs["router"].pid}) == {("127.0.0.1", router_port)}
    assert listening_ports({cluster.procs[n].pid for n in names}) == set()


def test_the_boat_follows_the_shore_link(cluster):
    """The mission service sees the shore station's liveliness come and go, logs it, and
    reports it in its status, which the shore reads when the link returns."""
    cluster.start_service("mission")
    with cluster.session() as s:
        wait_alive(s, {"mission"})
        status = Listener(s, "status/mission")
        token = s.liveliness().declare_token("sonarnav/itest/alive/shore-monitor")
        status.wait_for(lambda st: st.detail.get("shore_link_up") == 1.0)
        token.undeclare()
        _, st = status.wait_for(lambda st: st.detail.get("shore_link_up") == 0.0 and
                                st.detail.get("shore_link_changes") == 2)
        token = s.liveliness().declare_token("sonarnav/itest/alive/shore-monitor")
        status.wait_for(lambda st: st.detail.get("shore_link_up") == 1.0 and st.detail.get("shore_link_changes") == 3)
    log = cluster.log("mission")
    assert "shore link lost" in log and "shore link up" in log
