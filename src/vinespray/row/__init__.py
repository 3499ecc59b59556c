"""Row descriptions: foliage boundaries along a vineyard row (model) and their files (io)."""

from vinespray.row.io import load_row, parse_row, parse_row_yaml, row_to_mapping, save_row
from vinespray.row.model import Row, Segment, make_segment

__all__ = [
    "Row",
    "Segment",
    "load_row",
    "make_segment",
    "parse_row",
    "parse_row_yaml",
    "row_to_mapping",
    "save_row",
]
