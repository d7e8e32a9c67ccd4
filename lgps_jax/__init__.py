"""lgps_jax: learning a grasping expert's preferences from a handful of labels (LGPS), in JAX."""

from lgps_jax._xla_flags import ensure_safe_cpu_scheduler

ensure_safe_cpu_scheduler()

__version__ = "0.1.0"
