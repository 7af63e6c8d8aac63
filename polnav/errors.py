"""The one exception type polnav raises for bad user input."""

__all__ = ["PolnavError"]


class PolnavError(ValueError):
    """Bad input that a user can fix (a bad argument, file, frame or time).

    A ``ValueError`` so callers that catch that keep working; the CLI turns it into one line on
    stderr and exit code 2.
    """
