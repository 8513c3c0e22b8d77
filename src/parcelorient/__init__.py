"""parcelorient: how each parcel lies on a conveyor belt, from a top and a side depth camera."""

__version__ = "0.1.0"
