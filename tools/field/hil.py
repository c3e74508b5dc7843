"""Hardware in the loop: `sonarnav sim SCENARIO --instruments nmea,maestro` runs the boat's
instrument adapters and thruster driver with the very configuration files of deploy/boat/
(deploy/boat-mavlink/ for an ArduPilot boat), while the plant speaks the instruments'
real protocols over pseudo-terminals, UDP and TCP on loopback.

What changes in those files, and nothing else: the device paths and ports (to the
simulated devices), the Zenoh connection (the simulation's router, no credentials) and
the clock (the simulation's).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from ...services.shell.config import ConfigError, load_toml
from ...services.plant.instruments import InstrumentSimParams
from ...services.shell.registry import service_class
from ...services.shell.runtime import ZenohConfig, config_class
from .deploy import deploy_dir

KINDS = {
    "nmea": "GPS as NMEA on a serial port (a pseudo-terminal), heading as NMEA over UDP",
    "gpsd": "GPS from gpsd's JSON over TCP, heading as NMEA over UDP",
    "maestro": "thrusters through a Pololu Maestro on a serial port (a pseudo-terminal)",
    "mavlink": "an ArduPilot flight controller over MAVLink UDP: GPS, heading and thrusters",
    "ais": "an AIS receiver's !AIVDM sentences over UDP: the scenario's vessels with ais_mmsi",
}
FILES = {  # (deployment, file) of each adapter's configuration
    "gps-nmea": ("boat", "config/gps.toml"),
    "gps-gpsd": ("boat", "alternatives/gps-gpsd.toml"),
    "heading": ("boat", "config/heading.toml"),
    "actuator-maestro": ("boat", "config/actuator.toml"),
    "actuator-mavlink": ("boat-mavlink", "config/actuator.toml"),
    "ais": ("boat", "config/ais.toml"),
}


def parse_kinds(text: str) -> tuple[str, ...]:
    kinds = tuple(k.strip() for k in text.split(",") if k.strip())
    unknown = [k for k in kinds if k not in KINDS]
    if unknown or not kinds:
        raise ConfigError(f"--instruments: {', '.join(unknown) or 'nothing'}: choose from {', '.join(KINDS)} "
                          f"(comma-separated, e.g. nmea,maestro)")
    if "nmea" in kinds and "gpsd" in kinds:
        raise ConfigError("--instruments: nmea and gpsd are two ways to the same GPS: choose one")
    if "mavlink" in kinds and len(set(kinds) - {"ais"}) > 1:
        raise ConfigError("--instruments: with mavlink the flight controller is the GPS, the heading and the "
                          "thrusters: give it alone (or with ais)")
    return kinds


def _load(service: str, which: str, root: Path):
    dep, rel = FILES[which]
    return load_toml(config_class(service_class(service)), root / dep / rel)


def boat_configs(kinds: tuple[str, ...], out: Path, endpoint: str, vehicle: str, free_port,
                 root: Path | None = None, faults: tuple[str, ...] = ()) -> tuple[dict[str, Any], InstrumentSimParams]:
    """The adapters' configurations (deploy/'s, re-pointed at the simulated devices) and
    what the plant must simulate (with `faults`, "KIND@T0-T1" in simulated seconds)."""
    root = root or deploy_dir()
    dev = out / "dev"
    dev.mkdir(parents=True, exist_ok=True)
    configs: dict[str, Any] = {}
    sim: dict[str, Any] = {}

    def rewire(cfg, params):
        return replace(cfg, zenoh=ZenohConfig(connect=(endpoint,)), params=params,
                       runtime=replace(cfg.runtime, vehicle=vehicle, clock="sim", state_dir=str(out / "state")))

    def nmea_device(service: str, which: str) -> None:
        """An instrument that sends NMEA over UDP or a serial port, as its file says."""
        cfg = _load(service, which, root)
        if cfg.params.link.kind == "udp":
            link = replace(cfg.params.link, listen=f"127.0.0.1:{free_port('udp')}")
            sim.update({service: "nmea-udp", f"{service}_at": link.listen})
        else:
            link = replace(cfg.params.link, device=str(dev / service))
            sim.update({service: "nmea-serial", f"{service}_at": link.device})
        configs[service] = rewire(cfg, replace(cfg.params, link=link))

    if "nmea" in kinds or "gpsd" in kinds:
        if "nmea" in kinds:
            cfg = _load("gps", "gps-nmea", root)
            path = str(dev / "gps")
            link = replace(cfg.params.link, device=path) if cfg.params.link.kind == "serial" else \
                replace(cfg.params.link, listen=f"127.0.0.1:{free_port('udp')}")
            sim.update(gps="nmea-serial" if link.kind == "serial" else "nmea-udp",
                       gps_at=path if link.kind == "serial" else link.listen)
        else:
            cfg = _load("gps", "gps-gpsd", root)
            link = replace(cfg.params.link, connect=f"127.0.0.1:{free_port('tcp')}")
            sim.update(gps="gpsd", gps_at=link.connect)
        configs["gps"] = rewire(cfg, replace(cfg.params, link=link))
        nmea_device("heading", "heading")
    if "maestro" in kinds:
        cfg = _load("actuator", "actuator-maestro", root)
        maestro = replace(cfg.params.maestro, link=replace(cfg.params.maestro.link, device=str(dev / "maestro")))
        configs["actuator"] = rewire(cfg, replace(cfg.params, maestro=maestro))
        sim.update(thrusters="maestro", maestro=maestro)
    if "mavlink" in kinds:
        cfg = _load("actuator", "actuator-mavlink", root)
        port = free_port("udp")
        configs["actuator"] = rewire(cfg, replace(cfg.params, mavlink=replace(cfg.params.mavlink,
                                                                              url=f"udpin:127.0.0.1:{port}")))
        sim.update(autopilot_at=f"127.0.0.1:{port}")
    if "ais" in kinds:
        nmea_device("ais", "ais")
    return configs, InstrumentSimParams(**sim, faults=tuple(faults))


def linked(status) -> bool:
    """Whether an adapter's status says its instrument is there."""
    d = status.detail
    return d.get("link_up", 0.0) >= 1.0 or d.get("heartbeats", 0.0) > 0
