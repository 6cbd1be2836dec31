"""The loaders' one error type."""

from fcstack.core.errors import InputError


class ConfigError(InputError):
    """A parameter file is missing, unreadable or holds a bad value."""
