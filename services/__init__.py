"""sonarnav services: pure algorithm cores (core.py) under thin Zenoh shells (service.py)."""
