"""fabsim pipelines, scenes, I/O and reports (no Qt, no command line here).

FABSIM_THREADS=N in the environment caps the native threads (the tests'
single-thread switch is FABSIM_THREADS=1); `--threads N` does the same per run.
"""
import os as _os

if _os.environ.get("FABSIM_THREADS"):
    from fabsim import _core as _c

    _c.set_num_threads(int(_os.environ["FABSIM_THREADS"]))
