"""Field work: installing a boat and a shore station (deploy, certs), the boat's real
instruments — hardware-in-the-loop simulation with the deployment's own instrument
configurations (hil), the dock-side check (check), a stand-alone simulator of the
instruments (simulate) and their bench (latency) — and sonar data recorded and replayed
(recorder)."""
