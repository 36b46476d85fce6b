"""The one exception type rockrotate raises for bad input or unmeasurable data."""


class RockrotateError(ValueError):
    """A one-line, user-facing error that names the file or parameter and the bad value."""
