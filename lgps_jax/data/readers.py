"""File readers shared by the loaders: RGB PNGs, float depth TIFFs, delimited label rows and ``.npz`` archives.

Each reader checks what it read and raises :class:`DataError` naming the file, the value and
what was expected, so that a loader never hands a malformed array to the pipeline.
"""

from __future__ import annotations

import zipfile
from collections.abc import Collection
from pathlib import Path

import cv2
import numpy as np
import tifffile

from lgps_jax.data.errors import DataError


def require_file(path: Path) -> Path:
    """Returns ``path`` if it is a file, else raises :class:`DataError`."""
    if not path.is_file():
        raise DataError(f"{path}: file not found (expected it next to the scene's other files)")
    return path


def read_rgb(path: Path, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Reads an 8-bit colour image as RGB ``(H, W, 3)`` uint8.

    ``shape`` = expected ``(H, W)``, or ``None`` to accept any size.
    """
    # IMREAD_UNCHANGED so that a grey, 16-bit or RGBA file is reported rather than silently converted.
    image = cv2.imread(str(require_file(path)), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DataError(f"{path}: OpenCV could not decode the image (corrupt or not an image file)")
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise DataError(
            f"{path}: image is {image.dtype} of shape {image.shape}; expected uint8 of shape (H, W, 3)"
        )
    if shape is not None and image.shape[:2] != tuple(shape):
        raise DataError(f"{path}: image shape {image.shape}; expected {(*shape, 3)}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_depth(path: Path, shape: tuple[int, int] | None = None, fill_holes: bool = False) -> np.ndarray:
    """Reads a single-channel depth TIFF as ``(H, W)`` float32 with every value finite and positive.

    ``shape`` = expected ``(H, W)``, or ``None`` to accept any size. A sensor's hole (a non-finite
    value, or zero or below: a depth is a distance in front of the camera) is an error, unless
    ``fill_holes``: then the holes are inpainted from the depth around them (:func:`fill_depth_holes`).
    """
    try:
        depth = tifffile.imread(require_file(path))
    except DataError:
        raise
    except Exception as err:  # tifffile raises several types for damaged files
        raise DataError(f"{path}: could not read the TIFF ({type(err).__name__}: {err})") from err
    if depth.dtype.kind not in "fiu" or depth.ndim != 2:
        raise DataError(
            f"{path}: depth is {depth.dtype} of shape {depth.shape}; expected a real (H, W) array"
        )
    if shape is not None and depth.shape != tuple(shape):
        raise DataError(f"{path}: depth shape {depth.shape}; expected {tuple(shape)}")
    depth = depth.astype(np.float32, copy=False)
    if fill_holes:
        return fill_depth_holes(depth, source=path)
    if message := depth_holes(depth):
        raise DataError(f"{path}: {message} (inpaint the holes first, e.g. read_depth(..., fill_holes=True) "
                        "or the command line's --fill-depth-holes)")
    return depth


def _hole_mask(depth: np.ndarray) -> np.ndarray:
    """Where an RGB-D sensor measured nothing: a non-finite value, or zero or below."""
    return ~(np.isfinite(depth) & (depth > 0))


def depth_holes(depth: np.ndarray) -> str | None:
    """What is wrong with a depth image ``(H, W)``'s values, or ``None`` when all are finite and > 0."""
    holes = _hole_mask(depth)
    if not holes.any():
        return None
    y, x = np.argwhere(holes)[0]
    non_finite = int((~np.isfinite(depth)).sum())
    return (f"depth has {non_finite} non-finite values and {int(holes.sum()) - non_finite} at or below 0 "
            f"(first {depth[y, x]} at row {y}, column {x}); expected finite, positive depth everywhere")


def fill_depth_holes(depth: np.ndarray, source: str | Path = "depth") -> np.ndarray:
    """Depth ``(H, W)`` with its holes inpainted: ``(H, W)`` float32, every value finite and positive.

    Holes are the values an RGB-D sensor writes where it measured nothing: non-finite ones and zeros
    (or below). They are filled by OpenCV's Navier-Stokes inpainting from the valid depth around
    them, as GG-CNN prepares Cornell's depth (OpenCV's other method, Telea's, filled the same holes
    of a Cornell depth image with errors of about the depth itself). ``source`` names the depth in errors.
    """
    depth = np.asarray(depth, np.float32)
    if depth.ndim != 2:
        raise DataError(f"{source}: depth of shape {depth.shape}; expected (H, W)")
    holes = _hole_mask(depth)
    if not holes.any():
        return depth
    if holes.all():
        raise DataError(f"{source}: every one of the {depth.size} depth values is a hole (non-finite or <= 0); "
                        "expected some measured depth to fill the holes from")
    filled = cv2.inpaint(np.where(holes, 0.0, depth).astype(np.float32), holes.astype(np.uint8), 3, cv2.INPAINT_NS)
    # Inpainting interpolates between valid values, so it stays within their range.
    return np.clip(filled, depth[~holes].min(), depth[~holes].max())


def read_rows(path: Path, n_columns: int, sep: str | None = None) -> np.ndarray:
    """Reads a text file of numeric rows into ``(N, n_columns)`` float64; blank lines are ignored.

    ``sep`` = the field separator (``None``: any whitespace). NaN and inf parse as such; callers
    decide what to do with them. A row with the wrong field count or a non-number raises a
    :class:`DataError` naming the file and the 1-based line number.
    """
    try:
        text = require_file(path).read_text()
    except UnicodeDecodeError as err:
        raise DataError(f"{path}: not a text file ({err})") from err
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split(sep)
        try:
            if len(fields) != n_columns:
                raise ValueError
            rows.append([float(field) for field in fields])
        except ValueError:
            raise DataError(
                f"{path}, line {number}: {line!r}; expected {n_columns} numbers separated by "
                f"{'whitespace' if sep is None else repr(sep)}"
            ) from None
    return np.asarray(rows, dtype=np.float64).reshape(-1, n_columns)


def read_npz(path: str | Path, what: str, expected: str, names: Collection[str] | None = None,
             optional: bool = False) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` archive: all of them, or those in ``names`` (each one required
    unless ``optional``, and then only those the archive holds).

    ``what`` names the kind of file and ``expected`` what it should be, for the message of the
    :class:`DataError` raised when the file is absent, not an archive (an ``.npy``, a truncated
    zip), holds an array that cannot be read, or lacks a required one.
    """
    if not Path(path).is_file():
        raise DataError(f"{what} {path}: no such file; {expected}")
    try:
        archive = np.load(path)
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ValueError(f"holds one {type(archive).__name__}, not an archive of arrays")
        with archive:
            arrays = {name: archive[name] for name in archive.files if names is None or name in names}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:  # np.load's ways of refusing a file
        raise DataError(f"{what} {path} cannot be read ({e}); {expected}") from e
    if not optional and names is not None and (missing := set(names) - set(arrays)):
        raise DataError(f"{what} {path} lacks arrays {sorted(missing)}; {expected}")
    return arrays
