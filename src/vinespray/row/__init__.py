"""Row descriptions: foliage boundaries along a vineyard row (model) and their files (io)."""

from vinespray.row.model import Row, Segment, make_segment

__all__ = ["Row", "Segment", "make_segment"]
