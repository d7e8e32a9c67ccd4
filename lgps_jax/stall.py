"""Noticing a computation that stops using CPU: the XLA:CPU deadlock of jaxlib 0.10.

When that deadlock strikes (experiments/RESULTS.md, Notes), every thread of the process waits on
another and the call never returns; a live computation, a compilation or file reading always uses
some CPU time. A watchdog thread samples the process's CPU time (all threads) and calls back once it
has stayed idle for a while (:func:`cpu_stall_guard`); a script's entry point restarts itself then
(:func:`restart_on_cpu_stall`): the experiments are seeded, so a rerun gives the same figures.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def cpu_stall_guard(on_stall: Callable[[float], None], seconds: float = 120.0, poll: float = 5.0,
                    busy_fraction: float = 0.05) -> Iterator[None]:
    """Calls ``on_stall(idle_seconds)`` (once, from a watchdog thread) if, inside the block, the
    process uses under ``busy_fraction`` of one core in every ``poll`` interval for ``seconds``.

    Only meaningful where the computation runs on the CPU: waiting for an accelerator leaves the
    CPU idle legitimately.
    """
    if seconds <= 0 or poll <= 0:
        raise ValueError(f"cpu_stall_guard: seconds={seconds} and poll={poll}; expected both > 0")
    stop = threading.Event()

    def watch() -> None:
        last_cpu, last_busy = time.process_time(), time.monotonic()
        while not stop.wait(poll):
            cpu, now = time.process_time(), time.monotonic()
            if cpu - last_cpu > busy_fraction * poll:
                last_busy = now
            elif now - last_busy >= seconds:
                on_stall(now - last_busy)
                return
            last_cpu = cpu

    watcher = threading.Thread(target=watch, name="lgps-cpu-stall-guard", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        stop.set()
        watcher.join()


RESTARTS_ENV = "LGPS_STALL_RESTARTS"  # how many times this command line has restarted already


@contextlib.contextmanager
def restart_on_cpu_stall(restarts: int = 2, seconds: float = 120.0, poll: float = 5.0) -> Iterator[None]:
    """For a script's entry point: when the block stalls (:func:`cpu_stall_guard`), say so and run the
    same command line again in this process's place, at most ``restarts`` times; then exit with
    status 3. Does nothing unless jax computes on the CPU.
    """
    import jax

    if jax.default_backend() != "cpu":
        yield
        return
    done = int(os.environ.get(RESTARTS_ENV, "0"))
    command = [sys.executable, *sys.orig_argv[1:]]

    def on_stall(idle: float) -> None:
        sys.stdout.flush()
        why = (f"lgps_jax: no CPU time used for {idle:.0f} s: the XLA:CPU deadlock of jaxlib 0.10 "
               "(experiments/RESULTS.md, Notes)")
        if done >= restarts:
            print(f"{why}; still there after {done} restarts, giving up", file=sys.stderr, flush=True)
            os._exit(3)
        print(f"{why}; restarting ({done + 1} of {restarts}): {' '.join(command)}", file=sys.stderr, flush=True)
        os.environ[RESTARTS_ENV] = str(done + 1)
        os.execv(sys.executable, command)

    with cpu_stall_guard(on_stall, seconds, poll):
        yield
