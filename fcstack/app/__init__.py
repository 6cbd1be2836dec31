"""What each command does, as plain functions with typed options: no argument parsing, no printing for
people (progress lines go through a ``progress`` callback), no exit codes. Bad input raises ``InputError``.
"""
