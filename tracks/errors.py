"""The one error type for user input: every loader and validator of the project raises it."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input (a file, a key, a value, a command-line argument).

    ``source`` names the file or option, ``location`` the line or key (optional),
    ``message`` what was found and what is allowed. ``str()`` gives the one line the
    command line prints.
    """

    def __init__(self, source: str, message: str, location: str | int | None = None):
        self.source = str(source)
        self.location = location
        self.message = message
        where = self.source if location is None else f"{self.source}:{location}"
        super().__init__(f"{where}: {message}")


class InputWarning(UserWarning):
    """Input that loads but deserves the user's attention (e.g. a self-crossing track)."""
