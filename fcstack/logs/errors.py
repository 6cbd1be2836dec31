"""The one exception the log layer raises for bad input or unreadable files."""

from fcstack.core.errors import InputError


class LogError(InputError):
    """A flight log cannot be written or read; the message is one line, fit to show a user."""
