"""`parcelorient evaluate`: the thesis's laboratory and field tests (chapter 6), made reproducible.

metrics.py  pure metrics: IoU matching, symmetry-aware angle error, confusion matrices, grades
samples.py  what one frame contributes (per camera and per parcel) and how samples add up to figures
simrun.py   scenarios on the simulator, both methods on the same frames, in worker processes
dataset.py  labelled real images (YOLO-OBB, labelme, arrows.csv)
report.py   report.md with the thesis-style plots
thesis.py   the thesis's published figures
run.py      the evaluation as one call: an EvaluationRequest in, every figure (and the JSON, the report) out
"""


class EvaluationError(ValueError):
    """A bad suite, frame count or dataset: the CLI reports it in one line."""
