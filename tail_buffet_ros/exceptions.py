"""Exceptions of tail_buffet_ros: each names what is wrong and what is allowed."""


class ConfigError(ValueError):
    """A tail configuration value is missing, unknown, of the wrong type or out of range."""


class DimensionError(ValueError):
    """An array has the wrong shape for the role it is given."""


class DataFileError(ValueError):
    """An input data file (e.g. a measured cross-PSD) is unreadable or violates its format."""


class SilError(RuntimeError):
    """A node of a software-in-the-loop run failed or the run overran its time limit."""
