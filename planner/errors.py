"""The domain's exceptions. The CLI turns them into exit status 2, the service into error replies."""

from __future__ import annotations


class BadInput(ValueError):
    """A request or argument the detector cannot accept; the message names the field.

    For an item of a list (`states[k]`, a path's waypoint k) `index` is k and `detail` the
    message without its location, so that a caller can name the item its own way (a file's
    line); `detail` is the whole message otherwise.
    """

    def __init__(self, message: str, *, field: str | None = None, index: int | None = None, detail: str | None = None) -> None:
        super().__init__(message)
        self.field = field
        self.index = index
        self.detail = message if detail is None else detail


class ModelError(BadInput):
    """A robot or cell file that cannot be loaded; the message names the file and the field."""

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None) -> None:
        where = f"{file}: " if file else ""
        where += f"{field}: " if field else ""
        super().__init__(where + message, field=field)
        self.file = file


class UnknownName(BadInput):
    """A robot, cell or shape name that does not exist."""
