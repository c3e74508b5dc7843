"""The deployment directories: `sonarnav deploy check`, and the systemd units as systemd
itself reads them."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sonarnav.tools import deploy

DEPLOY = Path(__file__).resolve().parents[1] / "deploy"


@pytest.mark.parametrize("host", ["boat", "shore"])
def test_shipped_deployments_check_out(host):
    errors, notes = deploy.check(DEPLOY / host)
    assert errors == []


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
        text = src.read_text().replace("/opt/sonarnav/.venv/bin/sonarnav", str(exe))
        text = text.replace("User=sonarnav", "User=root").replace("Group=sonarnav", "Group=root")
        (tmp_path / src.name).write_text(text)
        units.append(src.name)
    shutil.copy(tmp_path / "sonarnav@.service", tmp_path / "sonarnav@monitor.service")
    check = [u for u in units if u != "sonarnav@.service"] + ["sonarnav@monitor.service"]
    proc = subprocess.run(["systemd-analyze", "verify", *check], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0 and proc.stderr.strip() == "", proc.stderr
