"""XLA flags that must be in the environment before the JAX backend starts.

jaxlib 0.10.x on the XLA CPU backend can deadlock at random in vmapped Cholesky /
triangular-solve gradients (the GP fits of this package). Turning off the
concurrency-optimised scheduler cures it. We add the flag only when the user has not set
it either way, and keep every other flag the user gave.
"""

import os

_FLAG_NAME = "xla_cpu_enable_concurrency_optimized_scheduler"


def ensure_safe_cpu_scheduler() -> None:
    """Adds the flag, off, to ``XLA_FLAGS`` unless that already sets it either way."""
    flags = os.environ.get("XLA_FLAGS", "")
    if _FLAG_NAME not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --{_FLAG_NAME}=false".strip()
