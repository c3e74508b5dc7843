"""Running a mission in simulation: scenario files and the built-in scenarios, the
multi-process launcher over Zenoh (sim), and the deterministic in-process runner (inproc)."""
