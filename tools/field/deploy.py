"""`sonarnav deploy init DIR` and `sonarnav deploy check DIR`: the files of a boat and a
shore installation, and a check that they fit together.

`init` makes the certificate authority, the boat's and the shore's certificates, the
credentials (the boat router's dictionary, the boat services' password file, the shore's
password) and the two router configurations rendered from deploy/boat/router.json5 and
deploy/shore/router.json5 with this installation's paths and addresses.
"""

from __future__ import annotations

import json
import re
import secrets
from dataclasses import dataclass
from pathlib import Path

from .certs import make_certs

TEMPLATE_ROOT = "/etc/sonarnav/"


def deploy_dir() -> Path:
    """The deploy/ folder of a checkout (next to the package's sources)."""
    return Path(__file__).resolve().parents[2] / "deploy"


def template(name: str) -> str:
    """A file of the deploy/ folder."""
    here = deploy_dir() / name
    if here.exists():
        return here.read_text()
    raise FileNotFoundError(f"deploy/{name} not found next to the sonarnav sources ({here})")


@dataclass(frozen=True)
class Installation:
    root: Path
    boat_router: Path
    shore_router: Path
    services_password_file: Path
    local_endpoint: str
    link_endpoint: str


def init(out: str | Path, boat_address: str = "127.0.0.1", link_port: int = 7448, local_port: int = 7447,
         shore_local_port: int | None = None, extra_sans: tuple[str, ...] = ()) -> Installation:
    root = Path(out).resolve()
    root.mkdir(parents=True, exist_ok=True)
    ip_san = [f"IP:{boat_address}"] if re.fullmatch(r"[0-9.]+", boat_address) else [f"DNS:{boat_address}"]
    make_certs(root / "certs", {"boat": ["DNS:boat", "DNS:localhost", "IP:127.0.0.1", *ip_san, *extra_sans],
                                "shore": ["DNS:shore", "DNS:localhost", "IP:127.0.0.1", *extra_sans]})
    boat_pw, shore_pw = secrets.token_urlsafe(18), secrets.token_urlsafe(18)
    users = root / "users.txt"
    users.write_text(f"boat-services:{boat_pw}\nshore:{shore_pw}\n")
    users.chmod(0o600)
    pw_file = root / "boat-services.password"
    pw_file.write_text(boat_pw + "\n")
    pw_file.chmod(0o600)
    prefix = str(root) + "/"
    boat = template("boat/router.json5").replace(TEMPLATE_ROOT, prefix)
    boat = boat.replace('"tcp/127.0.0.1:7447"', f'"tcp/127.0.0.1:{local_port}"')
    boat = boat.replace('"tls/0.0.0.0:7448"', f'"tls/{boat_address}:{link_port}"')
    shore = template("shore/router.json5").replace(TEMPLATE_ROOT, prefix)
    shore = shore.replace('"tls/boat.local:7448"', f'"tls/{boat_address}:{link_port}"')
    shore = shore.replace('"SHORE-PASSWORD"', f'"{shore_pw}"')
    if shore_local_port is not None:
        shore = shore.replace('"tcp/127.0.0.1:7447"', f'"tcp/127.0.0.1:{shore_local_port}"')
    (root / "boat-router.json5").write_text(boat)
    shore_path = root / "shore-router.json5"
    shore_path.write_text(shore)
    shore_path.chmod(0o600)
    return Installation(root, root / "boat-router.json5", shore_path, pw_file, f"tcp/127.0.0.1:{local_port}",
                        f"tls/{boat_address}:{link_port}")


# --- checking a deployment directory ------------------------------------------------------------


@dataclass(frozen=True)
class Deployment:
    host: str
    router: str = "router.json5"
    services: tuple[str, ...] = ()
    external: tuple[str, ...] = ()
    base: str = ""  # another deployment directory (relative to this one) whose files stand in for missing ones


def serial_devices(name: str, params) -> list[str]:
    """The serial devices a service's configuration opens (its unit needs the dialout group)."""
    links = []
    if name in ("gps", "heading"):
        links.append(params.link)
    if name == "actuator" and params.driver == "maestro":
        links.append(params.maestro.link)
    devices = [link.device for link in links if link.kind == "serial"]
    if name == "actuator" and params.driver == "mavlink" and params.mavlink.url.startswith("/dev/"):
        devices.append(params.mavlink.url)
    return devices


def check(directory: str | Path) -> tuple[list[str], list[str]]:
    """(errors, notes) for a deployment directory: deployment.toml, config/NAME.toml for
    each service, systemd/ units and target, and the router's configuration."""
    import zenoh

    from ...schemas import keys as K
    from ...services.shell.config import ConfigError, load_toml
    from ...services.shell.registry import SERVICES, service_class
    from ...services.shell.runtime import config_class

    d = Path(directory)
    errors: list[str] = []
    notes: list[str] = []
    try:
        dep = load_toml(Deployment, d / "deployment.toml")
    except ConfigError as exc:
        return [str(exc)], notes
    base = (d / dep.base) if dep.base else None
    if base is not None and not (base / "deployment.toml").exists():
        return [f"deployment.toml: base {dep.base!r} is not a deployment directory"], notes

    def find(rel: str) -> Path:
        """This deployment's file, or its base's."""
        own = d / rel
        return own if own.exists() or base is None or not (base / rel).exists() else base / rel

    serial: dict[str, list[str]] = {}
    unknown = [s for s in dep.services if s not in SERVICES]
    if unknown:
        errors.append(f"deployment.toml: unknown services {unknown}; the services are {', '.join(SERVICES)}")
    vehicles = set()
    publishes: dict[str, str] = {}
    subscribes: dict[str, list[str]] = {}
    for name in (s for s in dep.services if s in SERVICES):
        cls = service_class(name)
        path = find(f"config/{name}.toml")
        try:
            cfg = load_toml(config_class(cls), path)
        except ConfigError as exc:
            errors.append(str(exc))
            continue
        if serial_devices(name, cfg.params):
            serial[name] = serial_devices(name, cfg.params)
        vehicles.add(cfg.runtime.vehicle)
        for s in cls.publishes_for(cfg.params):
            publishes[s] = name
        for s in cls.subscribes_for(cfg.params):
            subscribes.setdefault(s, []).append(name)
        if cfg.runtime.clock == "sim":
            subscribes.setdefault("sim/clock", []).append(name)
    if len(vehicles) > 1:
        errors.append(f"the services' configs name different vehicles: {sorted(vehicles)}")
    vehicle = next(iter(vehicles), "asv1")
    external = set(dep.external)
    for suffix, users in sorted(subscribes.items()):
        if suffix in publishes or suffix in external or "*" in external:
            continue
        if users == ["monitor"]:
            continue  # the monitor records whatever is there (in the field, no sim/truth)
        errors.append(f"{suffix}: {', '.join(users)} subscribe{'s' if len(users) == 1 else ''} to it, but no service "
                      f"of this deployment publishes it and deployment.toml does not list it as external")
    for suffix in sorted(external - {"*"}):
        if suffix in subscribes:
            notes.append(f"{suffix}: expected from outside sonarnav's services (for {', '.join(subscribes[suffix])})")
    # systemd: the target wants exactly these services and the router
    systemd_dir = d / "systemd" if (d / "systemd").exists() or base is None else base / "systemd"
    target = next(systemd_dir.glob("*.target"), None) if systemd_dir.exists() else None
    if target is None:
        errors.append("systemd/: no .target grouping the services")
    else:
        wants = set()
        for line in target.read_text().splitlines():
            if line.strip().startswith("Wants="):
                wants |= set(line.split("=", 1)[1].split())
        want_services = {w[len("sonarnav@"):-len(".service")] for w in wants if w.startswith("sonarnav@")}
        if want_services != set(dep.services):
            errors.append(f"{target.name} wants {sorted(want_services)} but deployment.toml runs {sorted(dep.services)}")
        if "sonarnav-router.service" not in wants:
            errors.append(f"{target.name} does not want sonarnav-router.service")
        for unit in ("sonarnav-router.service", "sonarnav@.service"):
            path = find(f"systemd/{unit}")
            text = path.read_text() if path.exists() else ""
            if not text:
                errors.append(f"systemd/{unit} is missing")
                continue
            for needed in ("Type=notify", "WatchdogSec=", "Restart=on-failure", "User="):
                if needed not in text:
                    errors.append(f"systemd/{unit}: no {needed}")
            if unit == "sonarnav@.service" and "After=sonarnav-router.service" not in text:
                errors.append(f"systemd/{unit}: not ordered after the router")
            if unit == "sonarnav@.service" and serial and "SupplementaryGroups=dialout" not in text:
                errors.append(f"systemd/{unit}: {', '.join(sorted(serial))} open serial devices "
                              f"({', '.join(sum(serial.values(), []))}) but the unit is not in the dialout group "
                              f"(SupplementaryGroups=dialout)")
    for name, devices in sorted(serial.items()):
        notes.append(f"{name}: opens {', '.join(devices)} (check on the dock: sonarnav instruments check {d})")
    viewer_unit = "sonarnav-viewer.service" in (target.read_text() if target is not None else "")
    if "monitor" in dep.services or viewer_unit:
        analytics = find("xdg/rerun/analytics.json")
        try:
            off = json.loads(analytics.read_text()).get("analytics_enabled") is False
        except (OSError, ValueError):
            off = False
        units = ["sonarnav@.service"] + (["sonarnav-viewer.service"] if viewer_unit else [])
        for name in units:
            unit = find(f"systemd/{name}")
            if not off or "XDG_CONFIG_HOME=/etc/sonarnav/xdg" not in (unit.read_text() if unit.exists() else ""):
                errors.append(f"xdg/rerun/analytics.json must turn Rerun's usage analytics off and {name} point "
                              f"XDG_CONFIG_HOME at /etc/sonarnav/xdg: the {dep.host} has no internet and must not try")
    if viewer_unit:
        unit = find("systemd/sonarnav-viewer.service")
        text = unit.read_text() if unit.exists() else ""
        if "--serve-web" not in text:
            errors.append("systemd/sonarnav-viewer.service: missing, or not serving the web viewer (rerun --serve-web)")
        elif "TimeoutStopSec=" not in text or "User=" not in text:
            errors.append("systemd/sonarnav-viewer.service: needs TimeoutStopSec= and an unprivileged User=")
    # the router, and its access control
    try:
        conf = zenoh.Config.from_file(str(find(dep.router)))
    except Exception as exc:  # zenoh's own parser says what is wrong
        errors.append(f"{dep.router}: {exc}")
        return errors, notes
    acl = json.loads(conf.get_json("access_control") or "null") or {}
    if dep.host == "boat":
        if not acl.get("enabled"):
            errors.append(f"{dep.router}: access control is not enabled on the boat's router")
        elif acl.get("default_permission") != "deny":
            errors.append(f"{dep.router}: access control must deny by default")
        else:
            rules = {r["id"]: r for r in acl.get("rules", [])}
            subjects = {s["id"]: s for s in acl.get("subjects", [])}
            policy_of = {}
            for p in acl.get("policies", []):
                for s in p.get("subjects", []):
                    policy_of.setdefault(s, []).extend(p.get("rules", []))
            local = [s for s, v in subjects.items() if "usernames" in v and not v.get("cert_common_names")]
            shore = [s for s, v in subjects.items() if v.get("cert_common_names")]

            def covered(subject_ids, key, permission, message, flow):
                for sid in subject_ids:
                    for rid in policy_of.get(sid, []):
                        r = rules.get(rid, {})
                        if r.get("permission") == permission and message in r.get("messages", []) and \
                                flow in r.get("flows", ["ingress", "egress"]) and \
                                any(zenoh.KeyExpr(k).includes(zenoh.KeyExpr(key)) for k in r.get("key_exprs", [])):
                            return True
                return False

            used = set(publishes) | set(subscribes)
            for suffix in sorted(used):
                key = K.key(vehicle, suffix)
                if not covered(local, key, "allow", "put", "ingress"):
                    errors.append(f"{dep.router}: the boat's services may not put {key}")
                if not covered(local, key, "allow", "declare_subscriber", "ingress"):
                    errors.append(f"{dep.router}: the boat's services may not subscribe to {key}")
            for suffix in ("control/guidance", "control/thrust", "planning/path", "nav/pose"):
                key = K.key(vehicle, suffix)
                if not covered(shore, key, "deny", "put", "ingress"):
                    errors.append(f"{dep.router}: nothing denies the shore a put to {key}")
            if not covered(shore, K.key(vehicle, "sensors/sonar/ping"), "allow", "declare_subscriber", "ingress"):
                notes.append(f"{dep.router}: the shore may not subscribe to the telemetry")
    listen = json.loads(conf.get_json("listen/endpoints") or "[]")
    if isinstance(listen, dict):
        listen = listen.get("router", [])
    for ep in listen:
        if ep.startswith("tcp/") and not ep.startswith(("tcp/127.", "tcp/[::1]", "tcp/localhost")):
            errors.append(f"{dep.router}: {ep} listens unencrypted beyond this host; the link must be tls/")
    return errors, notes
