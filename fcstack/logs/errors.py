"""The one exception the log layer raises for bad input or unreadable files."""


class LogError(Exception):
    """A flight log cannot be written or read; the message is one line, fit to show a user."""
