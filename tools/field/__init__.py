"""Field work: the boat's real instruments — hardware-in-the-loop simulation with the
deployment's own instrument configurations, the dock-side check, and a stand-alone
simulator of the instruments."""
