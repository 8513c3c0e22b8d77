"""Training data: simulator frames with YOLO labels, and other label formats converted to YOLO's."""


class DatasetError(ValueError):
    """A dataset cannot be written or read as asked; the message says why."""
