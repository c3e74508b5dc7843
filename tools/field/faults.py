"""What the simulated instruments can be told to do wrong (`sonarnav instruments simulate
--fault KIND@T0-T1`); a module of its own so that the CLI can list them cheaply."""

FAULTS = {
    "unplug": "every device gone: pseudo-terminals closed and their paths removed, sockets closed, no heartbeats",
    "gps-no-fix": "the GPS reports no fix (quality 0)",
    "gps-silent": "the GPS sends nothing",
    "heading-silent": "the heading sensor sends nothing",
    "garbage": "bytes that are not sentences, and truncated sentences, between the sentences",
    "bad-checksum": "every sentence's checksum is wrong",
    "scrambled": "nothing but noise on the NMEA lines (a baud-rate mismatch)",
    "autopilot-silent": "the flight controller stops sending (no heartbeat)",
    "disarm": "the flight controller is disarmed",
    "mode-manual": "the flight controller is in MANUAL",
}
