"""Atomic, validated checkpoints of pytrees (flax msgpack serialisation).

A checkpoint is one msgpack file holding a ``kind`` tag, a JSON-able ``meta`` dict (config,
history, ...) and the leaves of a pytree keyed by their paths (``jax.tree_util.keystr``), so any
pytree (nnx states, optax states) round-trips into the structure of a template. Writes go to a temporary file in the same folder, are
fsync'ed and then renamed over the target, so a crash mid-write leaves the previous good file in
place. Reads check the tag and that the stored tree matches the expected structure and shapes.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

FORMAT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file is missing, corrupt, of another kind, or does not fit the model."""


def save(path: str | os.PathLike, kind: str, tree: Any, meta: dict) -> None:
    """Writes ``tree`` (a pytree of arrays) and ``meta`` to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "meta": json.dumps(meta),
        "tree": _flat(jax.device_get(tree)),
    }
    data = serialization.msgpack_serialize(payload)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_meta(path: str | os.PathLike, kind: str) -> dict:
    """The ``meta`` dict of a checkpoint (e.g. to rebuild the model it needs before :func:`load`)."""
    return _read(Path(path), kind)[1]


def load(path: str | os.PathLike, kind: str, template: Any) -> tuple[Any, dict]:
    """Reads a checkpoint written by :func:`save` into the structure of ``template``.

    Returns ``(tree, meta)``. Raises :class:`CheckpointError` naming the file when it is missing,
    unreadable, of another kind, or when a leaf's path or shape differs from ``template``'s.
    """
    path = Path(path)
    stored, meta = _read(path, kind)
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    expected = {jax.tree_util.keystr(p): leaf for p, leaf in leaves}
    missing, extra = sorted(set(expected) - set(stored)), sorted(set(stored) - set(expected))
    if missing or extra:
        raise CheckpointError(
            f"checkpoint {path} does not match the model: missing {missing[:5]}, unexpected {extra[:5]}"
        )
    for key, leaf in expected.items():
        want, got = tuple(getattr(leaf, "shape", np.shape(leaf))), tuple(np.shape(stored[key]))
        if want != got:
            raise CheckpointError(f"checkpoint {path} does not match the model at {key}: stored shape {got}, expected {want}")
    return jax.tree_util.tree_unflatten(treedef, [np.asarray(stored[k]) for k in expected]), meta


def _flat(tree: Any) -> dict[str, np.ndarray]:
    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    return {jax.tree_util.keystr(p): np.asarray(leaf) for p, leaf in leaves}


def _read(path: Path, kind: str) -> tuple[Any, dict]:
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        payload = serialization.msgpack_restore(path.read_bytes())
        stored_kind = payload["kind"]
        meta = json.loads(payload["meta"])
        state = payload["tree"]
    except Exception as e:  # msgpack raises several unrelated types on corrupt input
        raise CheckpointError(f"checkpoint {path} is corrupt or not an lgps_jax checkpoint: {e}") from e
    if payload.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {path} has format_version {payload.get('format_version')}, expected {FORMAT_VERSION}"
        )
    if stored_kind != kind:
        raise CheckpointError(f"checkpoint {path} holds a {stored_kind!r}, expected a {kind!r}")
    return state, meta
