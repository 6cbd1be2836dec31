"""Exceptions of the link layer, each carrying a one-line message fit for a user."""


class LinkError(Exception):
    """A link could not be opened or used (bad connection string, missing device, port in use, bad key)."""


class LinkClosed(LinkError):
    """The other end went away: a closed pty, an unplugged serial adapter, a TCP peer that hung up."""
