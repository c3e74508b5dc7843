"""Every sonarnav process runs numpy's OpenBLAS and OpenCV on one thread unless told
otherwise: the matrices and images are small, and their threads spin against the other
services and study workers."""

import os
import subprocess
import sys

# a command run, as every service and study is started, then what its libraries were told
RUN = ("import os, sys, sonarnav.tools.cli as cli; sys.stdout = open(os.devnull, 'w'); "
       "cli.main(['scenario', 'list']); sys.stdout = sys.__stdout__; ")
PROBE = RUN + "import numpy; print(os.environ['OPENBLAS_NUM_THREADS'], len(os.listdir('/proc/self/task')))"
CV_PROBE = RUN + "import cv2; print(cv2.getNumThreads())"


def run(code: str, **env) -> list[str]:
    # none of the libraries' settings: a machine may set its own (OPENBLAS_CORETYPE, say)
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("OPENBLAS", "OPENCV"))}
    return subprocess.run([sys.executable, "-c", code], env={**clean, **env}, capture_output=True, text=True,
                          timeout=60, check=True).stdout.split()


def test_one_blas_thread_by_default_and_the_environment_has_the_last_word():
    out = run(PROBE)
    assert (out[0], int(out[1])) == ("1", 1)  # the interpreter's own thread only: OpenBLAS started none
    assert run(PROBE, OPENBLAS_NUM_THREADS="2")[0] == "2"  # a user's own setting is kept


def test_one_opencv_thread_by_default_and_the_environment_has_the_last_word():
    assert run(CV_PROBE) == ["1"]
    assert run(CV_PROBE, OPENCV_FOR_THREADS_NUM="2") == ["2"]


def test_importing_the_command_sets_nothing():
    assert run("import os, sonarnav.tools.cli; print([k for k in os.environ if k.startswith(('OPENBLAS', 'OPENCV'))])") \
        == ["[]"]
