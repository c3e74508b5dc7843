"""The deployment directories: `sonarnav deploy check`, and the systemd units as systemd
itself reads them."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sonarnav.tools.field import deploy

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"


@pytest.mark.parametrize("host", ["boat", "boat-mavlink", "shore"])
def test_shipped_deployments_check_out(host):
    errors, notes = deploy.check(DEPLOY / host)
    assert errors == []


@pytest.mark.parametrize("host", ["boat", "boat-mavlink"])
def test_the_boat_needs_nothing_from_outside_but_the_shore(host):
    """Every key a boat service reads comes from a boat service: the instruments' adapters
    (gps, heading; on an ArduPilot boat the actuator's flight controller) included."""
    from sonarnav.services.shell.config import load_toml

    dep = load_toml(deploy.Deployment, DEPLOY / host / "deployment.toml")
    assert dep.external == ("mission/command",)
    errors, notes = deploy.check(DEPLOY / host)
    assert not any("sim/" in n or "sensors/" in n for n in notes), notes


def test_serial_devices_need_the_dialout_group(tmp_path):
    d = copy(tmp_path)
    unit = d / "systemd" / "sonarnav@.service"
    unit.write_text(unit.read_text().replace("SupplementaryGroups=dialout\n", ""))
    errors, _ = deploy.check(d)
    assert any("dialout" in e and "gps" in e and "/dev/sonarnav-maestro" in e for e in errors), errors


def test_rerun_analytics_must_be_off_on_the_boat(tmp_path):
    d = copy(tmp_path)
    f = d / "xdg" / "rerun" / "analytics.json"
    f.write_text(f.read_text().replace("false", "true"))
    errors, _ = deploy.check(d)
    assert any("analytics" in e for e in errors), errors


@pytest.mark.parametrize("host", ["boat", "shore"])
def test_the_shipped_analytics_file_is_one_rerun_reads_as_off(tmp_path, host):
    exe = Path(sys.executable).with_name("rerun")
    out = subprocess.run([str(exe), "analytics", "config"], capture_output=True, text=True, timeout=60,
                         env={"XDG_CONFIG_HOME": str(DEPLOY / host / "xdg"), "HOME": str(tmp_path),
                              "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0 and '"analytics_enabled": false' in out.stdout, out.stdout + out.stderr


def test_rerun_analytics_must_be_off_for_the_shore_viewer(tmp_path):
    d = tmp_path / "shore"
    shutil.copytree(DEPLOY / "shore", d)
    unit = d / "systemd" / "sonarnav-viewer.service"
    unit.write_text(unit.read_text().replace("Environment=XDG_CONFIG_HOME=/etc/sonarnav/xdg\n", ""))
    errors, _ = deploy.check(d)
    assert any("analytics" in e and "sonarnav-viewer.service" in e for e in errors), errors
    unit.unlink()
    errors, _ = deploy.check(d)
    assert any("sonarnav-viewer.service" in e for e in errors), errors


def test_a_deployment_on_a_base_takes_the_missing_files_from_it(tmp_path):
    shutil.copytree(DEPLOY / "boat", tmp_path / "boat")
    shutil.copytree(DEPLOY / "boat-mavlink", tmp_path / "boat-mavlink")
    assert deploy.check(tmp_path / "boat-mavlink")[0] == []
    shutil.rmtree(tmp_path / "boat")
    errors, _ = deploy.check(tmp_path / "boat-mavlink")
    assert errors == ["deployment.toml: base '../boat' is not a deployment directory"]


def copy(tmp_path, host="boat"):
    d = tmp_path / host
    shutil.copytree(DEPLOY / host, d)
    return d


def test_a_missing_publisher_is_named(tmp_path):
    d = copy(tmp_path)
    dep = d / "deployment.toml"
    dep.write_text(dep.read_text().replace('"guidance", ', ""))
    errors, _ = deploy.check(d)
    assert any(e.startswith("control/guidance: actuator") for e in errors), errors
    assert any("wants" in e and "guidance" in e for e in errors), errors  # the target still runs it


def test_a_bad_service_config_is_named(tmp_path):
    d = copy(tmp_path)
    cfg = d / "config" / "planner.toml"
    cfg.write_text(cfg.read_text().replace("pose_history_s", "pose_histroy_s"))
    errors, _ = deploy.check(d)
    assert any("unknown key 'pose_histroy_s'" in e for e in errors), errors


def test_acl_gaps_are_found(tmp_path):
    d = copy(tmp_path)
    router = d / "router.json5"
    router.write_text(router.read_text().replace('"sonarnav/asv1/control/**", ', ""))
    errors, _ = deploy.check(d)
    assert any("nothing denies the shore a put to sonarnav/asv1/control/guidance" in e for e in errors), errors
    router.write_text(router.read_text().replace('default_permission: "deny"', 'default_permission: "allow"'))
    errors, _ = deploy.check(d)
    assert any("must deny by default" in e for e in errors)


def test_plain_tcp_beyond_the_host_is_refused(tmp_path):
    d = copy(tmp_path)
    router = d / "router.json5"
    router.write_text(router.read_text().replace('"tls/0.0.0.0:7448"', '"tcp/0.0.0.0:7448"'))
    errors, _ = deploy.check(d)
    assert any("listens unencrypted" in e for e in errors)


def test_cli_exit_codes(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "deploy", "check", str(DEPLOY / "boat")],
                        capture_output=True, text=True)
    assert ok.returncode == 0 and "OK" in ok.stdout
    d = copy(tmp_path)
    (d / "config" / "sonar.toml").unlink()
    bad = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "deploy", "check", str(d)],
                         capture_output=True, text=True)
    assert bad.returncode == 1 and "sonar.toml: no such file" in bad.stdout


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
@pytest.mark.parametrize("host", ["boat", "shore"])
def test_units_verify(host, tmp_path):
    exe = Path(sys.executable).with_name("sonarnav")
    units = []
    for src in (DEPLOY / host / "systemd").iterdir():
        text = src.read_text().replace("/opt/sonarnav/.venv/bin/", f"{exe.parent}/")
        text = text.replace("User=sonarnav", "User=root").replace("Group=sonarnav", "Group=root")
        (tmp_path / src.name).write_text(text)
        units.append(src.name)
    shutil.copy(tmp_path / "sonarnav@.service", tmp_path / "sonarnav@monitor.service")
    check = [u for u in units if u != "sonarnav@.service"] + ["sonarnav@monitor.service"]
    proc = subprocess.run(["systemd-analyze", "verify", *check], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0 and proc.stderr.strip() == "", proc.stderr


@pytest.mark.parametrize("path", sorted((DEPLOY / "boat" / "alternatives").glob("*.toml")), ids=lambda p: p.name)
def test_the_alternative_configurations_are_valid_for_their_service(path):
    """Each is what /etc/sonarnav/SERVICE.toml becomes for other instruments (gps-gpsd.toml: gps)."""
    from sonarnav.services.shell.registry import service_class
    from sonarnav.services.shell.runtime import load_service_config

    cfg = load_service_config(service_class(path.stem.split("-")[0]), str(path))
    assert cfg.runtime.vehicle == "asv1" and cfg.zenoh.user == "boat-services"
