"""The boat's instrument adapters: each reads a device through its own protocol and publishes
what it reads on the bus — the GPS and the heading sensor (adapters.py, over the NMEA and
gpsd reader nmea.py), the AIS receiver (ais.py). Each runs as a service of its own."""
