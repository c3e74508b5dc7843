"""Two network namespaces joined by a veth pair, for tests of two machines on one link (the
boat and the shore, the shore and a laptop). Needs root and iproute2; skips, saying why,
where the machine forbids them."""

import os
import shutil
import subprocess
import uuid
from contextlib import contextmanager

import pytest


def sh(*args, check=True):
    return subprocess.run(args, capture_output=True, text=True, check=check)


@contextmanager
def linked(prefix: str, ip_a: str, ip_b: str):
    """(namespace a, namespace b, a's device, b's device), each end up with its address /24."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2 (ip)")
    tag = uuid.uuid4().hex[:6]
    a, b = f"{prefix}a{tag}", f"{prefix}b{tag}"
    dev_a, dev_b = f"{prefix}va{tag}", f"{prefix}vb{tag}"
    probe = sh("ip", "netns", "add", a, check=False)
    if probe.returncode != 0:
        pytest.skip(f"this machine forbids network namespaces: {probe.stderr.strip()}")
    try:
        sh("ip", "netns", "add", b)
        sh("ip", "link", "add", dev_a, "type", "veth", "peer", "name", dev_b)
        for ns, dev, ip in ((a, dev_a, ip_a), (b, dev_b, ip_b)):
            sh("ip", "link", "set", dev, "netns", ns)
            sh("ip", "-n", ns, "addr", "add", f"{ip}/24", "dev", dev)
            sh("ip", "-n", ns, "link", "set", dev, "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        yield a, b, dev_a, dev_b
    finally:
        sh("ip", "netns", "del", a, check=False)
        sh("ip", "netns", "del", b, check=False)
