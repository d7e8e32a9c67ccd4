"""The label store: an expert's grasp labels in a plain JSON-lines file, appended atomically.

Format (one JSON object per line, UTF-8, ``\\n``-terminated; a file is valid when every line is)::

    {"scene": "/data/cornell/01/pcd0100r.png", "x": 310.5, "y": 240.0, "theta": 0.42,
     "opening": 35.0, "height": 38.0, "positive": true, "who": "alice", "when": "2026-12-14T20:55:05+00:00"}

* ``scene``: the scene's RGB file as given when labelling (``Scene.path``); labels are grouped by it.
* ``x, y, theta, opening, height``: the grasp in ``lgps_jax.geometry``'s convention (pixels, radians,
  theta in [-pi/2, pi/2)); ``opening`` is the grasp's width.
* ``positive``: ``true`` = the expert wants this grasp, ``false`` = the expert rejects it.
* ``who``, ``when``: who gave the label and when (ISO 8601).

Reading checks every line and raises :class:`LabelStoreError` naming the file and the line number of
the first malformed one (nothing is silently dropped). Two labels of the same scene and the same grasp
(to ``DUPLICATE_TOLERANCE``) are a duplicate, whatever their sign: :func:`append_label` refuses to add
one (:class:`DuplicateLabelError`) and :func:`read_labels` reports one already in the file.

:func:`append_label` holds an exclusive ``flock`` on the file while it validates the store and writes
the new line with one ``os.write`` on an ``O_APPEND`` descriptor, then fsyncs; a short or failed write
is truncated back, so concurrent writers and crashes never leave a torn or interleaved line.
"""

from __future__ import annotations

import dataclasses
import datetime
import fcntl
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lgps_jax.geometry import wrap_angle

# Same pixel / radian within this: the same grasp (a click or a float round trip, not a new label).
DUPLICATE_TOLERANCE = 1e-3

_FIELDS = {"scene": str, "x": float, "y": float, "theta": float, "opening": float, "height": float,
           "positive": bool, "who": str, "when": str}


class LabelStoreError(ValueError):
    """A label store line is malformed, or a label is invalid; the message names the file and line."""


class DuplicateLabelError(LabelStoreError):
    """A label for the same scene and grasp is already in the store."""


@dataclasses.dataclass(frozen=True)
class Label:
    """One expert label.

    Attributes:
      scene: the scene's RGB file path, as a string.
      grasp: ``(x, y, theta, opening, height)``.
      positive: True when the expert wants the grasp.
      who, when: the labeller and an ISO 8601 time.
    """

    scene: str
    grasp: tuple[float, float, float, float, float]
    positive: bool
    who: str = "unknown"
    when: str = ""

    def to_json(self) -> str:
        x, y, theta, opening, height = self.grasp
        return json.dumps({"scene": self.scene, "x": x, "y": y, "theta": theta, "opening": opening,
                           "height": height, "positive": self.positive, "who": self.who, "when": self.when})


def make_label(scene: str | os.PathLike, grasp: Sequence[float], positive: bool, who: str = "unknown",
               when: str | None = None) -> Label:
    """A validated :class:`Label`; ``grasp (5,)``; ``when`` defaults to now (UTC)."""
    g = np.asarray(grasp, np.float64).reshape(-1)
    if g.shape != (5,) or not np.all(np.isfinite(g)):
        raise LabelStoreError(f"grasp {np.asarray(grasp).tolist()}: expected 5 finite numbers "
                              "[x, y, theta, opening, height]")
    if g[3] <= 0 or g[4] <= 0:
        raise LabelStoreError(f"grasp {g.tolist()}: opening and height must be > 0")
    theta = float(wrap_angle(np.float64(g[2])))
    when = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds") if when is None else when
    return Label(scene=str(scene), grasp=(float(g[0]), float(g[1]), theta, float(g[3]), float(g[4])),
                 positive=bool(positive), who=str(who), when=str(when))


def _parse(path: Path, number: int, line: str) -> Label:
    where = f"{path}, line {number}"
    if not line.endswith("\n"):
        raise LabelStoreError(f"{where}: not terminated by a newline (a torn write?); expected one JSON object per line")
    try:
        record = json.loads(line)
    except json.JSONDecodeError as e:
        raise LabelStoreError(f"{where}: not valid JSON ({e.msg}): {line.strip()[:80]!r}") from e
    if not isinstance(record, dict):
        raise LabelStoreError(f"{where}: {type(record).__name__} {line.strip()[:80]!r}; expected a JSON object")
    missing = sorted(set(_FIELDS) - set(record))
    if missing:
        raise LabelStoreError(f"{where}: missing fields {missing}; expected {sorted(_FIELDS)}")
    for name, kind in _FIELDS.items():
        value = record[name]
        ok = isinstance(value, bool) if kind is bool else (
            isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            if kind is float else isinstance(value, str))
        if not ok:
            raise LabelStoreError(f"{where}: field {name!r} = {value!r}; expected a finite {kind.__name__}")
    try:
        return make_label(record["scene"], [record[k] for k in ("x", "y", "theta", "opening", "height")],
                          record["positive"], record["who"], record["when"])
    except LabelStoreError as e:
        raise LabelStoreError(f"{where}: {e}") from e


def _same(a: Label, b: Label) -> bool:
    d = np.abs(np.subtract(a.grasp, b.grasp))
    d[2] = abs(float(wrap_angle(np.float64(a.grasp[2] - b.grasp[2]))))
    return a.scene == b.scene and bool(np.all(d <= DUPLICATE_TOLERANCE))


def _duplicate_of(labels: Sequence[Label], label: Label) -> int | None:
    return next((i for i, other in enumerate(labels) if _same(other, label)), None)


def _read_text(path: Path, text: str) -> list[Label]:
    labels: list[Label] = []
    for number, line in enumerate(text.splitlines(keepends=True), start=1):
        label = _parse(path, number, line)
        j = _duplicate_of(labels, label)
        if j is not None:
            raise DuplicateLabelError(f"{path}, line {number}: duplicates line {j + 1} (scene {label.scene}, grasp "
                                      f"{list(label.grasp)}); expected each grasp labelled once")
        labels.append(label)
    return labels


def read_labels(path: str | os.PathLike) -> list[Label]:
    """Every label of the store at ``path``, in file order (a missing file is an error, an empty one is not)."""
    path = Path(path)
    if not path.is_file():
        raise LabelStoreError(f"label store {path} does not exist; expected a JSON-lines file (lgps label creates it)")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise LabelStoreError(f"label store {path}: not UTF-8 text at byte {e.start}") from e
    return _read_text(path, text)


def append_label(path: str | os.PathLike, label: Label) -> None:
    """Appends ``label`` to the store at ``path`` (created if absent), atomically and under a lock.

    Raises :class:`LabelStoreError` if the existing store is malformed and :class:`DuplicateLabelError`
    if it already holds a label of the same scene and grasp.
    """
    path = Path(path)
    if path.is_dir():
        raise LabelStoreError(f"label store {path} is a folder; expected a JSON-lines file (created if absent)")
    path.parent.mkdir(parents=True, exist_ok=True)
    data = (label.to_json() + "\n").encode("utf-8")
    fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        size = os.fstat(fd).st_size
        existing = _read_text(path, os.pread(fd, size, 0).decode("utf-8", errors="strict")) if size else []
        j = _duplicate_of(existing, label)
        if j is not None:
            old = existing[j]
            raise DuplicateLabelError(
                f"{path}: line {j + 1} already labels this grasp of {label.scene} "
                f"({'positive' if old.positive else 'negative'}, by {old.who} at {old.when}); not appended")
        try:
            written = os.write(fd, data)
            if written != len(data):
                raise OSError(f"short write: {written} of {len(data)} bytes")
            os.fsync(fd)
        except BaseException:
            # Never leave a torn line behind: the store stays exactly as it was.
            os.ftruncate(fd, size)
            raise
    except UnicodeDecodeError as e:
        raise LabelStoreError(f"label store {path}: not UTF-8 text at byte {e.start}") from e
    finally:
        os.close(fd)  # also releases the lock


def labels_by_scene(labels: Sequence[Label]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Groups labels by scene: ``{scene: (grasps (K, 5) float32, positive (K,) bool)}``, in first-seen order."""
    out: dict[str, tuple[list, list]] = {}
    for label in labels:
        grasps, positive = out.setdefault(label.scene, ([], []))
        grasps.append(label.grasp)
        positive.append(label.positive)
    return {s: (np.asarray(g, np.float32).reshape(-1, 5), np.asarray(p, bool)) for s, (g, p) in out.items()}
