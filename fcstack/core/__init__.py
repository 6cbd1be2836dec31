"""The domain every layer shares: value types, parameter dataclasses, quaternions, the wire contract's numbers.

Imports nothing of the project outside this package, and no I/O.
"""
