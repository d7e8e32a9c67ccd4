"""The exception and warning the data loaders raise for bad input files."""

from __future__ import annotations


class DataError(ValueError):
    """A data file is missing, truncated, corrupt, or holds values the pipeline cannot use.

    The message always names the file, the offending value and what was expected.
    """


class DataWarning(UserWarning):
    """A defect in a data file that the loader works around (e.g. a skipped NaN rectangle)."""
