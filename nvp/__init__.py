"""Shared foundations of the nvp stack: errors, file I/O, configuration hashing, paths, geometry."""

__version__ = "0.1.0"
