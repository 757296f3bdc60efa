"""The project's one exception family: everything a user can get wrong raises one of these.

Command-line entry points catch :class:`PlanarBattingError`, print its message as a single line
and exit non-zero, so a user never sees a traceback for bad input.
"""


class PlanarBattingError(Exception):
    """Base of every error this package raises on purpose."""


class ConfigError(PlanarBattingError, ValueError):
    """A configuration value or parameter is outside its allowed range."""
