"""The one error type for bad input, whatever layer finds it."""


class InputError(ValueError):
    """Bad input from the user (a file, an option, a device, a log): one line, exit status 2."""
