"""Shared foundations: errors, atomic I/O, configuration hashing, paths, geometry, sphere point sets,
the scene description, shared defaults and the task engine (``nvp.sweep``). Imports nothing of the project."""

__version__ = "0.1.0"
