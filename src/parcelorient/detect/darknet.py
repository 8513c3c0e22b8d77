"""The thesis's detector: a darknet YOLOv3 (or -tiny) `.cfg` + `.weights`, converted to ONNX here.

OpenCV 5 dropped its darknet importer, and pinning OpenCV 4 for one
detector would hold the whole project back; so the network is rebuilt as an ONNX graph and run
by the same ONNX Runtime path as every other model (docs/MODEL.md). Supported layers, with
darknet's semantics: convolutional (batch norm folded in: darknet divides by sqrt(var) + 1e-6;
activations leaky 0.1, linear, relu, logistic, mish), maxpool (darknet pads size - 1 in all,
(size - 1) // 2 before), upsample (nearest), route (concatenation of one or more layers), shortcut
(addition) and yolo. Each yolo layer is decoded inside the graph the way darknet decodes it:
x = (sigmoid(tx) + column) / grid width * input width, w = exp(tw) * anchor, objectness and
class scores through the logistic; all yolo layers together give one (1, N, 5 + classes)
output in input pixels, the YOLOv5 layout that detect.yolo reads.

The weights file is checked against the cfg before anything is built: OpenCV 4 reads a truncated
or overlong file silently and leaves garbage in the last layers; here it is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from parcelorient.detect.yolo import ModelError, YoloSettings

_ACTIVATIONS = ("leaky", "linear", "relu", "logistic", "mish")


@dataclass(slots=True)
class Section:
    kind: str
    options: dict[str, str] = field(default_factory=dict)
    line: int = 0

    def integer(self, key: str, default: int | None = None) -> int:
        return int(self._get(key, default))

    def number(self, key: str, default: float | None = None) -> float:
        return float(self._get(key, default))

    def integers(self, key: str) -> list[int]:
        return [int(v) for v in self._get(key, None).split(",") if v.strip()]

    def text(self, key: str, default: str) -> str:
        return str(self.options.get(key, default)).strip()

    def _get(self, key: str, default):
        if key in self.options:
            return self.options[key]
        if default is None:
            raise ModelError(f"darknet cfg line {self.line}: [{self.kind}] lacks '{key}'")
        return default


def parse_cfg(text: str) -> list[Section]:
    """The sections of a darknet cfg, in order ([net] first)."""
    sections: list[Section] = []
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].split(";", 1)[0].strip()
        if not line:
            continue
        if line.startswith("["):
            if not line.endswith("]"):
                raise ModelError(f"darknet cfg line {n}: '{line}' is not a [section]")
            sections.append(Section(line[1:-1].strip().lower(), {}, n))
        elif "=" in line and sections:
            key, value = line.split("=", 1)
            sections[-1].options[key.strip()] = value.strip()
        else:
            raise ModelError(f"darknet cfg line {n}: '{line}' is neither a [section] nor key=value")
    if not sections or sections[0].kind not in ("net", "network"):
        raise ModelError("a darknet cfg starts with [net]")
    return sections


@dataclass(frozen=True, slots=True)
class YoloHead:
    anchors: np.ndarray  # (na, 2) in input pixels
    classes: int


@dataclass(frozen=True, slots=True)
class Plan:
    """What the cfg describes, with the channels flowing through each layer."""

    width: int
    height: int
    channels: int
    layers: list[Section]
    out_channels: list[int]
    weight_counts: list[int]  # floats each layer reads from the weights file

    @property
    def n_floats(self) -> int:
        return sum(self.weight_counts)


def plan(sections: list[Section]) -> Plan:
    net, layers = sections[0], sections[1:]
    width, height, channels = net.integer("width"), net.integer("height"), net.integer("channels", 3)
    out: list[int] = []
    counts: list[int] = []
    c = channels
    for i, s in enumerate(layers):
        n_in = c
        if s.kind == "convolutional":
            filters, size, groups = s.integer("filters"), s.integer("size"), s.integer("groups", 1)
            if s.text("activation", "logistic") not in _ACTIVATIONS:
                raise ModelError(f"darknet cfg line {s.line}: activation {s.text('activation', '')} is not supported "
                                 f"({', '.join(_ACTIVATIONS)})")
            bn = s.integer("batch_normalize", 0)
            counts.append(filters * (4 if bn else 1) + filters * (n_in // groups) * size * size)
            c = filters
        elif s.kind == "route":
            refs = [_ref(i, r, s) for r in s.integers("layers")]
            if s.integer("groups", 1) != 1:
                raise ModelError(f"darknet cfg line {s.line}: route groups (YOLOv4-tiny) are not supported")
            c = sum(out[r] for r in refs)
            counts.append(0)
        elif s.kind == "shortcut":
            ref = _ref(i, s.integer("from"), s)
            if out[ref] != n_in:
                raise ModelError(f"darknet cfg line {s.line}: shortcut adds {out[ref]} to {n_in} channels")
            counts.append(0)
        elif s.kind in ("maxpool", "upsample", "yolo"):
            counts.append(0)
        else:
            raise ModelError(f"darknet cfg line {s.line}: layer [{s.kind}] is not supported (YOLOv3 and YOLOv3-tiny "
                             "use convolutional, maxpool, upsample, route, shortcut and yolo)")
        out.append(c)
    if not any(s.kind == "yolo" for s in layers):
        raise ModelError("the darknet cfg has no [yolo] layer: not a YOLO detector")
    return Plan(width, height, channels, layers, out, counts)


def _ref(i: int, r: int, s: Section) -> int:
    j = i + r if r < 0 else r
    if not 0 <= j < i:
        raise ModelError(f"darknet cfg line {s.line}: layer {r} does not name an earlier layer")
    return j


def _weights_header(path: Path, expected_floats: int) -> int:
    """The size of the weights file's header, refused unless exactly `expected_floats` follow it."""
    if not path.is_file():
        raise ModelError(f"darknet weights {path} do not exist; check cameras.<view>.weights or --weights")
    size = path.stat().st_size
    if size < 12:
        raise ModelError(f"darknet weights {path} are {size} bytes: not a weights file")
    with path.open("rb") as f:
        major, minor, _ = np.frombuffer(f.read(12), np.int32)
    header = 20 if (major * 10 + minor) >= 2 and major < 1000 and minor < 1000 else 16  # 'seen': int64 or int32
    n = (size - header) / 4
    if n != expected_floats:
        what = "short (truncated?)" if n < expected_floats else "long"
        raise ModelError(f"darknet weights {path} hold {n:g} values but the cfg needs {expected_floats}: the file is "
                         f"{what} or belongs to another cfg")
    return header


def read_weights(path: Path, expected_floats: int) -> np.ndarray:
    """The float32 weights after the header, refused unless there are exactly `expected_floats`."""
    header = _weights_header(path, expected_floats)
    return np.frombuffer(path.read_bytes()[header:], np.float32)


def check(cfg_path: Path, weights_path: Path) -> None:
    """What `convert` would refuse, found without building the network (a run's preflight): a
    missing or unsupported cfg, weights that do not fit it."""
    if not cfg_path.is_file():
        raise ModelError(f"darknet cfg {cfg_path} does not exist; check cameras.<view>.model or --model")
    _weights_header(weights_path, plan(parse_cfg(cfg_path.read_text(errors="replace"))).n_floats)


def convert(cfg_path: Path, weights_path: Path):
    """The darknet network as an onnx.ModelProto (see the module docstring)."""
    from onnx import helper, numpy_helper

    if not cfg_path.is_file():
        raise ModelError(f"darknet cfg {cfg_path} does not exist; check cameras.<view>.model or --model")
    p = plan(parse_cfg(cfg_path.read_text(errors="replace")))
    g = _Graph(read_weights(weights_path, p.n_floats), helper, numpy_helper)
    outputs: list[str] = []  # the tensor name of each layer
    heads: list[str] = []
    names: list[str] = []
    x, c, h, w = "images", p.channels, p.height, p.width
    sizes: list[tuple[int, int]] = []
    for i, s in enumerate(p.layers):
        name = f"l{i}"
        if s.kind == "convolutional":
            y, c, h, w = _convolutional(g, s, name, x, c, h, w)
        elif s.kind == "maxpool":
            y, h, w = _maxpool(g, s, name, x, h, w)
        elif s.kind == "upsample":
            k = s.integer("stride", 2)
            scales = g.const(f"{name}.scales", np.array([1, 1, k, k], np.float32))
            g.nodes.append(helper.make_node("Resize", [x, "", scales], [name], mode="nearest",
                                            coordinate_transformation_mode="asymmetric", nearest_mode="floor"))
            y, h, w = name, h * k, w * k
        elif s.kind == "route":
            refs = [_ref(i, r, s) for r in s.integers("layers")]
            y = outputs[refs[0]] if len(refs) == 1 else name
            if len(refs) > 1:
                g.nodes.append(helper.make_node("Concat", [outputs[r] for r in refs], [name], axis=1))
            c, (h, w) = p.out_channels[i], sizes[refs[0]]
        elif s.kind == "shortcut":
            g.nodes.append(helper.make_node("Add", [x, outputs[_ref(i, s.integer("from"), s)]], [f"{name}.sum"]))
            y = _activation(g.nodes, f"{name}.sum", name, s.text("activation", "linear"), helper, g.const)
        else:  # yolo
            y = x
            heads.append(_decode(g.nodes, g.const, name, x, s, c, h, w, p, helper))
            n_classes = s.integer("classes")
            names = names or (["box"] if n_classes == 1 else [f"class{k}" for k in range(n_classes)])
        outputs.append(y)
        sizes.append((h, w))
        x = y
    g.nodes.append(helper.make_node("Concat", heads, ["output0"], axis=1))
    return _model(g, p, names, cfg_path, weights_path)


@dataclass(slots=True)
class _Graph:
    """The ONNX graph being built: its nodes and initialisers, and how far the weights are read."""

    weights: np.ndarray
    helper: Any
    numpy_helper: Any
    nodes: list = field(default_factory=list)
    inits: list = field(default_factory=list)
    pos: int = 0

    def const(self, name: str, value: np.ndarray) -> str:
        self.inits.append(self.numpy_helper.from_array(np.asarray(value), name))
        return name

    def take(self, n: int) -> np.ndarray:
        """The next `n` floats of the weights file."""
        part = self.weights[self.pos:self.pos + n]
        self.pos += n
        return part


def _convolutional(g: _Graph, s: Section, name: str, x: str, c: int, h: int, w: int) -> tuple[str, int, int, int]:
    """A [convolutional] layer, batch norm folded in: (its output, channels, height, width)."""
    filters, size, stride = s.integer("filters"), s.integer("size"), s.integer("stride", 1)
    groups, bn = s.integer("groups", 1), s.integer("batch_normalize", 0)
    pad = size // 2 if s.integer("pad", 0) else s.integer("padding", 0)
    bias = g.take(filters)
    if bn:
        scale, mean, var = g.take(filters), g.take(filters), g.take(filters)
    kernel = g.take(filters * (c // groups) * size * size).reshape(filters, c // groups, size, size)
    if bn:  # darknet: (x - mean) / (sqrt(var) + 1e-6) * scale + bias
        k = scale / (np.sqrt(var) + 1e-6)
        kernel, bias = kernel * k[:, None, None, None], bias - mean * k
    g.nodes.append(g.helper.make_node("Conv", [x, g.const(f"{name}.w", kernel.astype(np.float32)),
                                               g.const(f"{name}.b", bias.astype(np.float32))], [f"{name}.conv"],
                                      kernel_shape=[size, size], strides=[stride, stride], group=groups,
                                      pads=[pad, pad, pad, pad]))
    y = _activation(g.nodes, f"{name}.conv", name, s.text("activation", "logistic"), g.helper, g.const)
    return y, filters, (h + 2 * pad - size) // stride + 1, (w + 2 * pad - size) // stride + 1


def _maxpool(g: _Graph, s: Section, name: str, x: str, h: int, w: int) -> tuple[str, int, int]:
    size, stride = s.integer("size", s.integer("stride", 1)), s.integer("stride", 1)
    total = s.integer("padding", size - 1)
    before = total // 2
    g.nodes.append(g.helper.make_node("MaxPool", [x], [name], kernel_shape=[size, size], strides=[stride, stride],
                                      pads=[before, before, total - before, total - before]))
    return name, (h + total - size) // stride + 1, (w + total - size) // stride + 1


def _model(g: _Graph, p: Plan, names: list[str], cfg_path: Path, weights_path: Path):
    """The checked ModelProto of the built graph, with the metadata the YOLO detector reads."""
    import onnx
    from onnx import TensorProto

    helper = g.helper
    graph = helper.make_graph(
        g.nodes, cfg_path.stem,
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, p.channels, p.height, p.width])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, None, 5 + len(names)])], g.inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="parcelorient")
    model.ir_version = 8
    for key, value in (("names", repr(dict(enumerate(names)))), ("task", "detect"),
                       ("imgsz", repr([p.height, p.width])),
                       ("source", f"darknet {cfg_path.name} + {weights_path.name}")):
        model.metadata_props.append(onnx.StringStringEntryProto(key=key, value=value))
    onnx.checker.check_model(model)
    return model


def _activation(nodes, x: str, name: str, kind: str, helper, const) -> str:
    if kind == "linear":
        nodes.append(helper.make_node("Identity", [x], [name]))
    elif kind == "leaky":
        nodes.append(helper.make_node("LeakyRelu", [x], [name], alpha=0.1))
    elif kind == "relu":
        nodes.append(helper.make_node("Relu", [x], [name]))
    elif kind == "logistic":
        nodes.append(helper.make_node("Sigmoid", [x], [name]))
    else:  # mish: x * tanh(softplus(x))
        nodes.append(helper.make_node("Softplus", [x], [f"{name}.sp"]))
        nodes.append(helper.make_node("Tanh", [f"{name}.sp"], [f"{name}.t"]))
        nodes.append(helper.make_node("Mul", [x, f"{name}.t"], [name]))
    return name


def _decode(nodes, const, name: str, x: str, s: Section, c: int, h: int, w: int, p: Plan, helper) -> str:
    """A yolo layer's (1, na * (5 + nc), h, w) output as (1, na * h * w, 5 + nc) boxes in input pixels."""
    nc = s.integer("classes")
    all_anchors = np.array(s.integers("anchors"), np.float32).reshape(-1, 2)
    mask = s.integers("mask") if "mask" in s.options else list(range(len(all_anchors)))
    anchors = all_anchors[mask]
    na = len(anchors)
    if c != na * (5 + nc):
        raise ModelError(f"darknet cfg line {s.line}: the yolo layer gets {c} channels, {na} anchors x (5 + {nc}) "
                         f"= {na * (5 + nc)} expected (filters of the conv before it)")
    if not math.isclose(s.number("scale_x_y", 1.0), 1.0):
        raise ModelError(f"darknet cfg line {s.line}: scale_x_y (YOLOv4) is not supported")
    gy, gx = np.mgrid[0:h, 0:w]
    grid = np.broadcast_to(np.stack([gx, gy], -1)[None], (na, h, w, 2)).reshape(1, -1, 2).astype(np.float32)
    anchor_grid = np.broadcast_to(anchors[:, None, None, :], (na, h, w, 2)).reshape(1, -1, 2).astype(np.float32)
    stride = np.array([p.width / w, p.height / h], np.float32)
    nodes += [
        helper.make_node("Reshape", [x, const(f"{name}.s1", np.array([1, na, 5 + nc, h, w], np.int64))], [f"{name}.r"]),
        helper.make_node("Transpose", [f"{name}.r"], [f"{name}.t"], perm=[0, 1, 3, 4, 2]),
        helper.make_node("Reshape", [f"{name}.t", const(f"{name}.s2", np.array([1, -1, 5 + nc], np.int64))],
                         [f"{name}.p"]),
        helper.make_node("Split", [f"{name}.p", const(f"{name}.split", np.array([2, 2, 1 + nc], np.int64))],
                         [f"{name}.xy", f"{name}.wh", f"{name}.rest"], axis=2),
        helper.make_node("Sigmoid", [f"{name}.xy"], [f"{name}.sxy"]),
        helper.make_node("Add", [f"{name}.sxy", const(f"{name}.grid", grid)], [f"{name}.gxy"]),
        helper.make_node("Mul", [f"{name}.gxy", const(f"{name}.stride", stride)], [f"{name}.bxy"]),
        helper.make_node("Exp", [f"{name}.wh"], [f"{name}.ewh"]),
        helper.make_node("Mul", [f"{name}.ewh", const(f"{name}.anchors", anchor_grid)], [f"{name}.bwh"]),
        helper.make_node("Sigmoid", [f"{name}.rest"], [f"{name}.srest"]),
        helper.make_node("Concat", [f"{name}.bxy", f"{name}.bwh", f"{name}.srest"], [f"{name}.boxes"], axis=2),
    ]
    return f"{name}.boxes"


def darknet_session(cfg_path: Path, weights_path: Path, settings: YoloSettings):
    """An ONNX Runtime session on the converted network."""
    from parcelorient.detect.yolo import open_session

    return open_session(cfg_path, settings, model_bytes=convert(cfg_path, weights_path).SerializeToString())


PAD_GREY = 127  # darknet letterboxes with grey 0.5
