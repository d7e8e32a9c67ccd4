"""Two physics back ends over one ``MjModel`` and one control sequence: C MuJoCo and MJX.

* :func:`rollout_c`: ``mujoco.rollout.rollout``, threads over the batch (the CPU path; ~tens of
  microseconds per step for this scene).
* :func:`make_rollout_mjx`: ``jax.jit`` of a ``lax.scan`` over time, ``vmap`` over the batch, with
  the MJX model closed over (as a jit argument it costs ~35x more per step on CPU). The GPU path:
  all candidates of a scene at once.

Both return the joint positions after every step, ``(B, T, nq)``.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


def full_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """``data``'s full physics state ``(nstate,)`` (time, qpos, qvel, act, ...), as rollout takes it."""
    state = np.empty(mujoco.mj_stateSize(model, _FULL))
    mujoco.mj_getState(model, data, state, _FULL)
    return state


def _check_controls(model: mujoco.MjModel, controls) -> np.ndarray:
    controls = np.asarray(controls, dtype=np.float64)
    if controls.ndim != 3 or controls.shape[-1] != model.nu:
        raise ValueError(f"controls of shape {controls.shape}; expected (B, T, {model.nu})")
    if not np.isfinite(controls).all():
        raise ValueError(f"controls hold {int((~np.isfinite(controls)).sum())} non-finite values; expected finite targets")
    return controls


def rollout_c(model: mujoco.MjModel, data0: mujoco.MjData, controls, nthread: int | None = None) -> np.ndarray:
    """C MuJoCo: from ``data0``'s state, applies ``controls`` ``(B, T, nu)``; returns qpos ``(B, T, nq)``."""
    controls = _check_controls(model, controls)
    nthread = nthread or min(os.cpu_count() or 1, len(controls))
    state0 = full_state(model, data0)
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    states, _ = mj_rollout.rollout(model, datas, state0[None], controls)
    # Full-physics states start with the time, then qpos.
    return states[..., 1 : 1 + model.nq]


def make_rollout_mjx(model: mujoco.MjModel):
    """MJX: returns ``run(qpos0 (nq,), qvel0 (nv,), controls (B, T, nu)) -> qpos (B, T, nq)``, jitted.

    The MJX model is built once here and closed over; the first call compiles (~20-30 s on CPU).
    """
    from mujoco import mjx

    mx = mjx.put_model(model)

    @jax.jit
    def run(qpos0, qvel0, controls):
        d0 = mjx.make_data(mx).replace(qpos=jnp.asarray(qpos0, jnp.float32), qvel=jnp.asarray(qvel0, jnp.float32))

        def one(ctrl):
            def step(d, u):
                d = mjx.step(mx, d.replace(ctrl=u))
                return d, d.qpos

            return jax.lax.scan(step, d0, ctrl)[1]

        return jax.vmap(one)(jnp.asarray(controls, jnp.float32))

    return run


def rollout_mjx(run, data0: mujoco.MjData, controls) -> jax.Array:
    """Runs a :func:`make_rollout_mjx` function from ``data0``'s state; qpos ``(B, T, nq)``."""
    controls = jnp.asarray(controls)
    if controls.ndim != 3:
        raise ValueError(f"controls of shape {controls.shape}; expected (B, T, nu)")
    return run(data0.qpos.copy(), data0.qvel.copy(), controls)
