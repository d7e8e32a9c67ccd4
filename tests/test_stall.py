"""The CPU-stall watchdog: an idle block is reported, a busy one is not, and a script restarts itself."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest

from lgps_jax.stall import RESTARTS_ENV, cpu_stall_guard


def _spin(seconds: float) -> None:
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass


def test_an_idle_block_is_reported_once():
    calls = []
    with cpu_stall_guard(calls.append, seconds=0.3, poll=0.05):
        time.sleep(1.0)
    assert len(calls) == 1 and 0.3 <= calls[0] < 1.0


def test_a_busy_block_is_not_reported():
    calls = []
    with cpu_stall_guard(calls.append, seconds=0.3, poll=0.05):
        _spin(1.0)
    assert calls == []


def test_nonpositive_windows_are_refused():
    with pytest.raises(ValueError, match="seconds=0"):
        with cpu_stall_guard(print, seconds=0):
            pass


def test_a_stalled_script_restarts_then_gives_up(tmp_path):
    script = tmp_path / "stalls.py"
    script.write_text(textwrap.dedent("""
        import os, time
        import lgps_jax
        from lgps_jax.stall import restart_on_cpu_stall
        print("run", os.environ.get("LGPS_STALL_RESTARTS", "0"), flush=True)
        with restart_on_cpu_stall(restarts=1, seconds=0.5, poll=0.1):
            time.sleep(30)
    """))
    env = {k: v for k, v in os.environ.items() if k != RESTARTS_ENV}
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 3
    assert done.stdout.split() == ["run", "0", "run", "1"]
    assert "restarting (1 of 1)" in done.stderr and "giving up" in done.stderr
