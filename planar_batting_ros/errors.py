"""The project's one exception family: everything a user can get wrong raises one of these.

Command-line entry points catch :class:`PlanarBattingError`, print its message as a single line
and exit non-zero, so a user never sees a traceback for bad input.
"""


class PlanarBattingError(Exception):
    """Base of every error this package raises on purpose."""


class ConfigError(PlanarBattingError, ValueError):
    """A configuration value or parameter is outside its allowed range."""


def exit_with(main, prog: str):
    """``sys.exit(main())`` for a ``python -m`` command: a PlanarBattingError is one line on
    stderr, ``<prog>: error: ...``, and exit status 2."""
    import sys

    try:
        sys.exit(main())
    except PlanarBattingError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        sys.exit(2)
