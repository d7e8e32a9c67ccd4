"""The error a caller of the candidate generator is expected to handle."""


class NoObjectError(ValueError):
    """No object was found in a scene (an empty table, or nothing that stands out from it).

    Callers that run over a dataset catch it and skip or report the scene; it is a ``ValueError``
    so code that already handles bad input handles it too.
    """
