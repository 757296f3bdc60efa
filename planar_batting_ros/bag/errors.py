"""The bag layer's errors: a bag that cannot be written, found or read."""

from planar_batting_ros.errors import PlanarBattingError


class BagError(PlanarBattingError):
    """A bag cannot be written, found or read (the message says which file and why)."""
