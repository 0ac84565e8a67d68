"""Ctrl-C stops a long benchmark or validation between runs: KeyboardInterrupt, not a hang."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest


# Each bound is well below the whole call on one thread (bench ≈ 160 s,
# validate ≈ 75 s here) and well above one run (validate's longest, a DP on
# FTP-75 with its warm-up plans, ≈ 15 s).
@pytest.mark.parametrize(
    "call, bound_s", [("hevopt.bench(threads=1)", 120), ("hevopt.validate(threads=1)", 45)]
)
def test_ctrl_c_interrupts_a_long_run(call, bound_s):
    script = (
        "import hevopt, sys\n"
        "print('started', flush=True)\n"
        "try:\n"
        f"    {call}\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True)\n"
        "    sys.exit(3)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "started"
    time.sleep(2.0)
    p.send_signal(signal.SIGINT)
    try:
        code = p.wait(timeout=bound_s)
    except subprocess.TimeoutExpired:
        p.kill()
        raise AssertionError(f"{call} did not stop on SIGINT")
    assert code == 3
    assert "interrupted" in p.stdout.read()
