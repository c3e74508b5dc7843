"""A Zenoh router in a Python process (eclipse-zenoh ships no zenohd binary on PyPI)."""

from __future__ import annotations

import json
import logging
import sys

from .runtime import StopFlag
from .sdnotify import Notifier

log = logging.getLogger("sonarnav")


def radio_qos(interfaces: list[str]) -> list[dict]:
    """Messages leaving through these interfaces (the radio to the shore) may be dropped
    under congestion: a reliable (BLOCK) message toward a cut or saturated link would
    otherwise hold up the router, and with it the boat's own pipeline, for up to 5 s."""
    return [{"id": "radio-may-drop", "messages": ["put", "delete"], "flows": ["egress"], "interfaces": interfaces,
             "overwrite": {"congestion_control": "drop"}}]


def run_router(listen: list[str], connect: list[str] | None = None, config_file: str = "",
               stop: StopFlag | None = None, radio_interfaces: list[str] | None = None) -> int:
    import zenoh

    stop = stop or StopFlag()
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    conf.insert_json5("mode", '"router"')
    if listen or not config_file:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect or not config_file:
        conf.insert_json5("connect/endpoints", json.dumps(connect or []))
    conf.insert_json5("scouting/multicast/enabled", "false")
    if radio_interfaces:
        conf.insert_json5("qos/network", json.dumps(radio_qos(radio_interfaces)))
    with zenoh.open(conf):
        log.info("router: listening on %s", ", ".join(listen) or "(config file endpoints)")
        notifier = Notifier()
        notifier.ready("router running")
        while not stop.event.wait(min(0.2, notifier.watchdog_period_s or 0.2)):
            notifier.watchdog()
        notifier.stopping()
    log.info("router: stopped")
    return 0


def main(listen: list[str], connect: list[str], config_file: str, radio_interfaces: list[str]) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s", stream=sys.stderr)
    stop = StopFlag()
    stop.install_signal_handlers()
    return run_router(listen, connect, config_file, stop, radio_interfaces)
