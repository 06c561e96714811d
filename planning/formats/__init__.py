"""POMDP file formats: Cassandra ``.pomdp`` and POMDPX readers and writers. Imports nothing of the
project but ``nvp`` and ``planning.model``."""
