"""Every sonarnav process runs numpy's OpenBLAS on one thread unless told otherwise: its
matrices are small, and its threads spin against the other services and study workers."""

import os
import subprocess
import sys

PROBE = ("import sonarnav.tools.cli, numpy, os; "
         "print(os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))")


def probe(**env):
    clean = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**clean, **env}, capture_output=True, text=True,
                         timeout=60, check=True).stdout.split()
    return out[0], int(out[1])


def test_one_blas_thread_by_default_and_the_environment_has_the_last_word():
    assert probe() == ("1", 1)  # the interpreter's own thread only: OpenBLAS started none
    assert probe(OPENBLAS_NUM_THREADS="2")[0] == "2"  # a user's own setting is kept
