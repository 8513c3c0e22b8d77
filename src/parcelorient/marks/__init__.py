"""The learned mark reader: a small fully convolutional network that finds the ISO 780 mark on a
face and says where its arrows point, trained here on printed faces drawn by the simulator.

    reader  MarkNet: the ArrowFinder that runs a trained ONNX model (ONNX Runtime, CPU)
    data    the training faces and their targets (parcelorient.sim.printing, then camera effects)
    train   the network and its training loop (PyTorch, the `train` extra), and the ONNX export

The network's input is the face's crop scaled so that its longer side is at most INPUT_PX, each
colour channel standardised over the face (so that the light level and the board's colour drop
out), padded to a multiple of PAD_TO. Its output, every STRIDE_PX input pixels: how
likely a mark's centre lies there (a heat map, after a sigmoid), where its arrows point (a unit
vector, image u right and v down) and its side (log of input pixels).
"""

INPUT_PX = 320  # the longest side of a face as the network reads it
STRIDE_PX = 4  # input pixels per output cell
PAD_TO = 32  # input sides are padded to a multiple of this (the network's deepest stride)
