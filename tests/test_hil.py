"""Hardware in the loop (`sonarnav sim --instruments`): the adapters run deploy/boat's own
configuration files, changed only where a simulation must change them."""

import pytest

from sonarnav.services.shell.config import ConfigError, load_toml, to_dict
from sonarnav.services.shell.registry import service_class
from sonarnav.services.shell.runtime import config_class
from sonarnav.tools.field.deploy import deploy_dir
from sonarnav.tools.field import hil

# where a simulation's configuration may differ from the boat's: the device's place, the
# Zenoh connection (the simulation's router, no credentials) and the clock
ALLOWED = {"zenoh", "runtime.clock", "runtime.vehicle", "runtime.state_dir", "params.link.device",
           "params.link.listen", "params.link.connect", "params.maestro.link.device", "params.mavlink.url"}


def flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and key != "zenoh":
            out.update(flat(v, key + "."))
        else:
            out[key] = v
    return out


def ports():
    n = iter(range(20000, 21000))
    return lambda kind="tcp": next(n)


@pytest.mark.parametrize("kinds", [("nmea", "maestro"), ("gpsd",), ("mavlink",), ("mavlink", "ais")])
def test_only_device_paths_the_connection_and_the_clock_change(kinds, tmp_path):
    configs, sim = hil.boat_configs(kinds, tmp_path, "tcp/127.0.0.1:7999", "asv1", ports())
    for name, cfg in configs.items():
        which = {"gps": "gps-gpsd" if "gpsd" in kinds else "gps-nmea", "heading": "heading",
                 "actuator": "actuator-mavlink" if "mavlink" in kinds else "actuator-maestro", "ais": "ais"}[name]
        dep, rel = hil.FILES[which]
        boat = load_toml(config_class(service_class(name)), deploy_dir() / dep / rel)
        a, b = flat(to_dict(boat)), flat(to_dict(cfg))
        changed = {k for k in a if a[k] != b[k]}
        assert changed <= ALLOWED, (name, changed - ALLOWED)
        assert cfg.runtime.clock == "sim" and cfg.zenoh.connect == ("tcp/127.0.0.1:7999",) and not cfg.zenoh.user
    if "ais" in kinds:
        assert sim.ais == "nmea-udp" and sim.ais_at == configs["ais"].params.link.listen and not sim.bus_ais
    if "mavlink" in kinds:
        assert set(configs) - {"ais"} == {"actuator"} and sim.autopilot_at and sim.bus_gps is False
    else:
        assert {"gps", "heading"} <= set(configs)
        assert sim.heading == "nmea-udp" and sim.heading_at == configs["heading"].params.link.listen
    if "maestro" in kinds:
        assert sim.maestro == configs["actuator"].params.maestro  # the same channels and pulse widths


@pytest.mark.parametrize("text, error", [
    ("nmea,gpsd", "choose one"),
    ("mavlink,maestro", "give it alone"),
    ("sonar", "choose from"),
    ("", "choose from"),
])
def test_bad_instrument_choices_are_explained(text, error):
    with pytest.raises(ConfigError, match=error):
        hil.parse_kinds(text)
