"""Errors raised on bad input data: one line naming the file and what was expected."""


class DataError(ValueError):
    """Bad or missing input data. ``str(e)`` is ``"<path>: expected ..., got ..."``."""
