"""The decision side of the line: pairing by time, tracking in the belt frame, the thesis's
decision per frame and one fused record per parcel, behind one object (`Line`)."""

from parcelorient.line.line import Line, LineStats, Step

__all__ = ["Line", "LineStats", "Step"]
