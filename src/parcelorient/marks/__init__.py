"""The learned mark reader: a small network that tells, for a window of a face, whether the ISO
780 mark is at its centre and which quarter its arrows point to, trained here on printed faces
drawn by the simulator.

    reader  MarkNet: the ArrowFinder that runs a trained ONNX model over the face (ONNX Runtime, CPU)
    data    the training windows and faces (parcelorient.sim.printing, then camera effects)
    train   the network, its training with hard negatives, and the ONNX export (PyTorch, the `train` extra)

The network reads WINDOW_PX square windows in which a mark, if there is one, is about MARK_PX
wide and at the centre (trained on marks of 0.74 to 1.35 times that: SIZE_SPREAD); it answers
five classes: no mark, or a mark whose arrows point right, up, left or down in the window. Being fully
convolutional, it reads every window STRIDE_PX apart over a whole picture in one pass, and the
reader runs it over a pyramid of the face (each level LEVEL_STEP smaller than the one before), so
that a mark of any size meets it at one level within a factor of sqrt(LEVEL_STEP) of MARK_PX.
A picture is normalised before it (parcelorient.marks.reader.normalised): each colour channel's
local mean taken away and divided by its local spread, so light, shading and ink colour drop out.
"""

WINDOW_PX = 48  # the side of a window the network reads
MARK_PX = 32  # a mark's side in it
SIZE_SPREAD = 0.3  # ... drawn from MARK_PX * exp(-0.3), 0.74 of it, to MARK_PX * exp(0.3), 1.35 of it
STRIDE_PX = 8  # windows step by this over a picture (the network's stride)
LEVEL_STEP = 1.6  # between the scales of the face's pyramid
SMALLEST_PX = 24  # marks smaller than this in the frame are not looked for (too few pixels to read)
CLASSES = ("none", "right", "up", "left", "down")  # the network's outputs, in order
