"""The boat's router: mutual TLS toward the shore and access control, proven with
separate processes (a session's own puts reach its own subscribers whatever the ACL)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from conftest import free_port, wait_listening
from sonarnav.schemas import encode
from sonarnav.schemas import messages as m
from sonarnav.services.shell import runtime
from sonarnav.services.shell.config import to_dict, to_toml
from sonarnav.services.shell.registry import service_class
from sonarnav.tools.field import deploy

pytestmark = pytest.mark.integration

SHORE = textwrap.dedent("""
    import json, sys, time, zenoh
    endpoint, ca, cert, key, user, password, out = sys.argv[1:8]
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    c.insert_json5("scouting/multicast/enabled", "false")
    tls = {"root_ca_certificate": ca, "enable_mtls": True}
    if cert:
        tls.update(connect_certificate=cert, connect_private_key=key)
    c.insert_json5("transport/link/tls", json.dumps(tls))
    if user:
        c.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
    try:
        s = zenoh.open(c)
    except Exception as exc:
        open(out, "w").write(json.dumps({"opened": False, "error": str(exc)}))
        sys.exit(0)
    seen, pings, fans = [], [], []
    sub = s.declare_subscriber("sonarnav/asv1/status/**", lambda smp: seen.append(str(smp.key_expr)))
    sub2 = s.declare_subscriber("sonarnav/asv1/sensors/sonar/ping", lambda smp: pings.append(1))
    sub3 = s.declare_subscriber("sonarnav/asv1/telemetry/sonar/fan", lambda smp: fans.append(1))
    guidance = bytes.fromhex(sys.argv[8])
    for _ in range(20):
        s.put("sonarnav/asv1/control/guidance", guidance)  # must never arrive
        s.put("sonarnav/asv1/mission/command", b"hello")   # allowed
        time.sleep(0.05)
    time.sleep(1.0)
    open(out, "w").write(json.dumps({"opened": True, "telemetry": len(seen), "pings": len(pings), "fans": len(fans)}))
    s.close()
""")


@pytest.fixture
def boat(tmp_path):
    link, local = free_port(), free_port()
    inst = deploy.init(tmp_path / "etc", boat_address="127.0.0.1", link_port=link, local_port=local)
    procs = []
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    log = open(tmp_path / "router.log", "wb")
    procs.append(subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", "router", "--config",
                                   str(inst.boat_router)], stdout=log, stderr=subprocess.STDOUT, env=env))
    wait_listening(local)
    # a real boat service, authenticated as the boat's services
    cls = runtime.config_class(service_class("actuator"))
    data = to_dict(cls())
    data["zenoh"].update(connect=[inst.local_endpoint], user="boat-services",
                         password_file=str(inst.services_password_file))
    data["runtime"]["status_period_s"] = 0.2
    cfg = tmp_path / "actuator.toml"
    cfg.write_text(to_toml(data))
    procs.append(subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", "service", "actuator", "--config",
                                   str(cfg)], stdout=open(tmp_path / "actuator.log", "wb"), stderr=subprocess.STDOUT,
                                  env=env))
    yield inst, tmp_path
    for p in procs:
        p.send_signal(signal.SIGTERM)
    for p in procs:
        p.wait(timeout=5)


def shore(inst, tmp, name, cert="shore", user="shore", password=None):
    users = dict(line.split(":", 1) for line in (inst.root / "users.txt").read_text().split())
    out = tmp / f"{name}.json"
    certs = inst.root / "certs"
    cmd_guidance = encode(m.GuidanceCommand(stamp_s=1.0, surge_ref=100, head_ref=100, state="tracking")).hex()
    args = [sys.executable, "-c", SHORE, inst.link_endpoint, str(certs / "ca.pem"),
            str(certs / f"{cert}.pem") if cert else "", str(certs / f"{cert}.key") if cert else "", user,
            password if password is not None else users.get(user, ""), str(out), cmd_guidance]
    subprocess.run(args, timeout=60, check=True)
    return json.loads(out.read_text())


def local_listener(inst, seconds, keys):
    """The boat side, in the test process: what reaches the boat's services."""
    import zenoh

    zc = runtime.ZenohConfig(connect=(inst.local_endpoint,), user="boat-services",
                             password_file=str(inst.services_password_file))
    got = {k: 0 for k in keys}
    s = zenoh.open(runtime.zenoh_config(zc))
    subs = [s.declare_subscriber(f"sonarnav/asv1/{k}", lambda smp, k=k: got.__setitem__(k, got[k] + 1)) for k in keys]
    return s, subs, got


def test_shore_gets_telemetry_and_puts_only_mission_commands(boat):
    import threading

    inst, tmp = boat
    s, subs, got = local_listener(inst, 0, ["control/guidance", "mission/command"])
    stop = threading.Event()

    def boat_traffic():  # what the boat's sonar and monitor publish
        ping = encode(m.SonarPing(stamp_s=1.0, ping_number=1, intensities=np.zeros((120, 500), np.uint8),
                                  beam_angles_rad=np.linspace(-1, 1, 120).astype("<f4"), range_resolution_m=0.06,
                                  sound_speed_m_s=1500.0))
        fan = encode(m.CompressedFan(stamp_s=1.0, ping_number=1, jpeg=b"\xff\xd8"))
        while not stop.is_set():
            s.put("sonarnav/asv1/sensors/sonar/ping", ping)
            s.put("sonarnav/asv1/telemetry/sonar/fan", fan)
            time.sleep(0.05)

    traffic = threading.Thread(target=boat_traffic)
    traffic.start()
    try:
        time.sleep(1.0)
        r = shore(inst, tmp, "shore")
        time.sleep(0.5)
    finally:
        stop.set()
        traffic.join()
        s.close()
    assert r["opened"] and r["telemetry"] > 0  # the actuator's status crossed the link
    assert r["fans"] > 10 and r["pings"] == 0  # JPEG fan images cross the radio; raw pings do not
    assert got["mission/command"] == 20  # the allowed command arrived
    assert got["control/guidance"] == 0  # the shore's put to the guidance key did not
    actuator = (tmp / "actuator.log").read_text()
    assert "running" in actuator


def test_a_peer_without_our_certificate_cannot_join(boat, tmp_path):
    inst, tmp = boat
    rogue = tmp_path / "rogue"
    rogue.mkdir()
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
                    "-keyout", "shore.key", "-out", "shore.pem", "-days", "30", "-subj", "/CN=shore",
                    "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1"], cwd=rogue, check=True,
                   capture_output=True)
    # a self-signed "shore" certificate (not from our CA)
    users = dict(line.split(":", 1) for line in (inst.root / "users.txt").read_text().split())
    out = tmp / "rogue.json"
    subprocess.run([sys.executable, "-c", SHORE, inst.link_endpoint, str(inst.root / "certs" / "ca.pem"),
                    str(rogue / "shore.pem"), str(rogue / "shore.key"), "shore", users["shore"], str(out), "00"],
                   timeout=60, check=True)
    assert json.loads(out.read_text())["opened"] is False
    # no client certificate at all
    assert shore(inst, tmp, "nocert", cert="")["opened"] is False
    # our certificate, but a wrong password
    assert shore(inst, tmp, "badpass", password="guess")["opened"] is False
