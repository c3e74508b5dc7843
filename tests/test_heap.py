"""A service keeps the memory it frees (runtime.keep_freed_memory): a ping's arrays, made and
freed at every ping, are not faulted in afresh from the kernel each time."""

import subprocess
import sys

import pytest

CHURN = """
import resource, sys
import numpy as np
from sonarnav.services.shell.runtime import keep_freed_memory
kept = keep_freed_memory() if sys.argv[1] == "keep" else None
def ping():  # a sonar ping's worth: four (120, 500) float32 arrays, written, then freed
    arrays = [np.ones((120, 500), np.float32) * k for k in range(4)]
    return sum(float(a[0, 0]) for a in arrays)
ping()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(200):
    ping()
print(kept, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def faults(mode: str) -> tuple[str, int]:
    out = subprocess.run([sys.executable, "-c", CHURN, mode], capture_output=True, text=True, timeout=60,
                         check=True).stdout.split()
    return out[0], int(out[1])


def test_arrays_freed_every_ping_are_not_faulted_in_again():
    kept, with_it = faults("keep")
    if kept != "True":
        pytest.skip("no glibc mallopt here")
    _, without = faults("default")
    # 200 pings of 960 kB: some 45 000 page faults with glibc's default thresholds
    assert without > 10_000 and with_it < 500, (without, with_it)
