"""Surface normals from a depth image.

Rule: with ``z(x, y)`` the depth and ``p`` the lateral size of one pixel in the depth's own
units, the slopes are ``gx = dz/dx / p`` and ``gy = dz/dy / p`` (dimensionless; central
differences inside the image, one-sided differences on its border, as ``jnp.gradient`` takes
them) and the normal is ``(-gx, -gy, 1) / |(-gx, -gy, 1)|``. Components are in image (x right,
y down) and along the depth axis; a surface facing the camera is ``(0, 0, 1)`` and the third
component is always positive.

``p`` sets the scale: a depth step of one ``p`` between neighbouring pixels is a 45 degree slope.
It is a constant (an orthographic approximation; a pinhole camera's pixel grows with depth), so
choose it for the depth of the objects: for a camera of focal length ``f`` pixels looking at
objects at depth ``z``, ``p = z / f``. Cornell (Kinect, f ~ 525 px, depth ~1.2 in its relative
units) gives ~0.0023; a simulated camera in metres gives ``distance / f`` metres.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


@jax.jit
def surface_normals(depth, pixel_size):
    """Unit normals ``(H, W, 3)`` float32 of a finite depth image ``(H, W)``.

    ``pixel_size``: lateral size of one pixel in depth units (see the module docstring).
    """
    depth = jnp.asarray(depth, jnp.float32)
    if depth.ndim != 2 or min(depth.shape) < 2:
        raise ValueError(f"surface_normals: depth has shape {depth.shape}; expected (H, W) with H, W >= 2")
    gy, gx = (g / pixel_size for g in jnp.gradient(depth))
    n = jnp.stack([-gx, -gy, jnp.ones_like(depth)], axis=-1)
    return n / jnp.linalg.norm(n, axis=-1, keepdims=True)
