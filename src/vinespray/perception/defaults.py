"""Defaults of the perception commands that the CLI shows without importing numpy."""

#: [m] foliage gaps at least this long split a detected row into segments (``--min-gap``)
DEFAULT_MIN_GAP = 0.3
