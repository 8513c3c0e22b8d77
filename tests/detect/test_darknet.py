"""The darknet path: a tiny YOLOv3-style cfg with random weights, converted to ONNX, against a
forward pass written here from darknet's definitions in NumPy."""

import numpy as np
import onnxruntime as ort
import pytest

from parcelorient.cli import main
from parcelorient.config import Config
from parcelorient.detect.darknet import convert, parse_cfg, plan
from parcelorient.detect.darknet_files import write_weights, yolov3_cfg
from parcelorient.detect.yolo import Layout, ModelError
from parcelorient.detect.base import DetectorKind
from parcelorient.detect.kinds import build_detector, check_detector
from parcelorient.types import Frame, View

TINY = """
[net]
width=64
height=64
channels=3

[convolutional]
batch_normalize=1
filters=8
size=3
stride=1
pad=1
activation=leaky

[maxpool]
size=2
stride=2

[convolutional]
batch_normalize=1
filters=16
size=3
stride=2
pad=1
activation=leaky

[convolutional]
batch_normalize=1
filters=16
size=1
stride=1
pad=1
activation=leaky

[shortcut]
from=-2
activation=linear

[maxpool]
size=2
stride=1

[convolutional]
size=1
stride=1
pad=1
filters=18
activation=linear

[yolo]
mask=3,4,5
anchors=4,6, 10,12, 20,16, 30,40, 50,50, 60,30
classes=1
num=6

[route]
layers=-4

[upsample]
stride=2

[route]
layers=-1, 1

[convolutional]
size=1
stride=1
pad=1
filters=18
activation=linear

[yolo]
mask=0,1,2
anchors=4,6, 10,12, 20,16, 30,40, 50,50, 60,30
classes=1
num=6
"""


def conv(x, w, b, stride, pad):
    """Plain 2D convolution, (c, h, w) input, darknet's zero padding."""
    c, h, wd = x.shape
    f, _, k, _ = w.shape
    xp = np.pad(x, ((0, 0), (pad, pad), (pad, pad)))
    oh, ow = (h + 2 * pad - k) // stride + 1, (wd + 2 * pad - k) // stride + 1
    out = np.zeros((f, oh, ow), np.float64)
    for i in range(k):
        for j in range(k):
            patch = xp[:, i:i + stride * oh:stride, j:j + stride * ow:stride]
            out += np.einsum("fc,chw->fhw", w[:, :, i, j], patch)
    return out + b[:, None, None]


def maxpool(x, size, stride):
    """darknet: size - 1 of padding in all, (size - 1) // 2 of it before, padded with -inf."""
    total = size - 1
    before = total // 2
    xp = np.pad(x, ((0, 0), (before, total - before), (before, total - before)), constant_values=-np.inf)
    oh, ow = (x.shape[1] + total - size) // stride + 1, (x.shape[2] + total - size) // stride + 1
    out = np.full((x.shape[0], oh, ow), -np.inf)
    for i in range(size):
        for j in range(size):
            out = np.maximum(out, xp[:, i:i + stride * oh:stride, j:j + stride * ow:stride])
    return out


def reference(cfg_text: str, weights: np.ndarray, image: np.ndarray) -> np.ndarray:
    """darknet's forward pass and yolo decoding, (N, 5 + classes) boxes in input pixels."""
    sections = parse_cfg(cfg_text)
    net, layers = sections[0], sections[1:]
    width, height = int(net.options["width"]), int(net.options["height"])
    x, pos, outs, boxes = image.astype(np.float64), 0, [], []
    sigmoid = lambda v: 1 / (1 + np.exp(-v))  # noqa: E731
    for i, s in enumerate(layers):
        o = {k: v for k, v in s.options.items()}
        if s.kind == "convolutional":
            f, k, stride = int(o["filters"]), int(o["size"]), int(o.get("stride", 1))
            pad = k // 2 if int(o.get("pad", 0)) else 0
            bias = weights[pos:pos + f]
            pos += f
            bn = int(o.get("batch_normalize", 0))
            if bn:
                scale, mean, var = weights[pos:pos + f], weights[pos + f:pos + 2 * f], weights[pos + 2 * f:pos + 3 * f]
                pos += 3 * f
            n = f * x.shape[0] * k * k
            w = weights[pos:pos + n].reshape(f, x.shape[0], k, k)
            pos += n
            y = conv(x, w, np.zeros(f) if bn else bias, stride, pad)
            if bn:
                y = ((y - mean[:, None, None]) / (np.sqrt(var[:, None, None]) + 1e-6) * scale[:, None, None]
                     + bias[:, None, None])
            x = np.where(y > 0, y, 0.1 * y) if o["activation"] == "leaky" else y
        elif s.kind == "maxpool":
            x = maxpool(x, int(o["size"]), int(o["stride"]))
        elif s.kind == "upsample":
            x = x.repeat(int(o["stride"]), axis=1).repeat(int(o["stride"]), axis=2)
        elif s.kind == "route":
            refs = [i + int(r) if int(r) < 0 else int(r) for r in o["layers"].split(",")]
            x = np.concatenate([outs[r] for r in refs], axis=0)
        elif s.kind == "shortcut":
            x = x + outs[i + int(o["from"])]
        elif s.kind == "yolo":
            anchors = np.array([float(v) for v in o["anchors"].split(",")]).reshape(-1, 2)
            mask = [int(v) for v in o["mask"].split(",")]
            nc, (_, h, w) = int(o["classes"]), x.shape
            for a, m in enumerate(mask):
                t = x[a * (5 + nc):(a + 1) * (5 + nc)]
                for r in range(h):
                    for c in range(w):
                        bx = (c + sigmoid(t[0, r, c])) / w * width
                        by = (r + sigmoid(t[1, r, c])) / h * height
                        bw, bh = np.exp(t[2, r, c]) * anchors[m, 0], np.exp(t[3, r, c]) * anchors[m, 1]
                        boxes.append([bx, by, bw, bh, *sigmoid(t[4:, r, c])])
        outs.append(x)
    assert pos == len(weights)
    return np.array(boxes)


@pytest.fixture
def tiny(tmp_path):
    cfg = tmp_path / "tiny.cfg"
    cfg.write_text(TINY)
    weights = tmp_path / "tiny.weights"
    write_weights(weights, TINY, np.random.default_rng(7), scale=0.2)
    return cfg, weights


def test_the_converted_network_computes_what_darknet_defines(tiny):
    cfg, weights = tiny
    session = ort.InferenceSession(convert(cfg, weights).SerializeToString())
    image = np.random.default_rng(3).random((3, 64, 64)).astype(np.float32)
    (out,) = session.run(None, {"images": image[None]})
    values = np.frombuffer(weights.read_bytes()[20:], np.float32).astype(np.float64)
    expected = reference(TINY, values, image)
    assert out.shape == (1, 3 * 16 * 16 + 3 * 32 * 32, 6)  # two heads, three anchors each
    np.testing.assert_allclose(out[0], expected, rtol=1e-4, atol=1e-3)


def test_the_weights_are_checked_against_the_cfg(tiny, tmp_path):
    cfg, weights = tiny
    p = plan(parse_cfg(TINY))
    assert p.n_floats == ((8 * 4 + 8 * 3 * 9) + (16 * 4 + 16 * 8 * 9) + (16 * 4 + 16 * 16) + (18 + 18 * 16)
                          + (18 + 18 * 24))
    short = tmp_path / "short.weights"
    short.write_bytes(weights.read_bytes()[:-40])  # ten values missing
    with pytest.raises(ModelError, match="short"):
        convert(cfg, short)
    long = tmp_path / "long.weights"
    long.write_bytes(weights.read_bytes() + b"\0" * 8)
    with pytest.raises(ModelError, match="long"):
        convert(cfg, long)


def test_unsupported_and_broken_cfgs_are_refused(tmp_path):
    for text, words in [("[convolutional]\nfilters=2", r"starts with \[net\]"),
                        ("[net]\nwidth=32\nheight=32\n[dropout]\nprobability=.5", "not supported"),
                        ("[net]\nwidth=32\nheight=32\n[convolutional]\nfilters=4\nsize=1\nactivation=leaky",
                         r"no \[yolo\]"),
                        ("[net]\nwidth=32\nheight=32\n[route]\nlayers=-3", "earlier layer")]:
        with pytest.raises(ModelError, match=words):
            plan(parse_cfg(text))


def test_config_detector_darknet_runs_the_converted_network(tiny):
    cfg, weights = tiny
    config = Config().with_detector(DetectorKind.DARKNET, str(cfg), str(weights))
    check_detector(config, config.cameras[View.TOP])
    detector = build_detector(config, config.cameras[View.TOP])
    assert detector.layout is Layout.V5 and detector.input_wh == (64, 64) and detector.names == {0: "box"}
    detector.detect(Frame(View.TOP, 0, 0.0, np.full((720, 1280, 3), 90, np.uint8)))  # runs end to end


def test_the_yolov3_cfg_is_darknets():
    # darknet's published yolov3.weights (80 classes) is 248,007,048 bytes: a 20-byte header and
    # 62,001,757 float32 values; 107 layers, the routes reaching back to layers 61 and 36
    p = plan(parse_cfg(yolov3_cfg(80)))
    assert (len(p.layers), p.n_floats) == (107, 62_001_757)
    assert (p.out_channels[36], p.out_channels[61], p.out_channels[74]) == (256, 512, 1024)


def test_convert_darknet_command_writes_an_onnx_file(tiny, tmp_path, capsys):
    cfg, weights = tiny
    out = tmp_path / "tiny.onnx"
    assert main(["model", "convert-darknet", str(cfg), str(weights), str(out)]) == 0
    assert ort.InferenceSession(str(out)).get_outputs()[0].shape[2] == 6
    assert main(["model", "convert-darknet", str(cfg), str(tmp_path / "none.weights"), str(out)]) == 2
    assert "do not exist" in capsys.readouterr().err


def test_the_preflight_check_refuses_what_convert_would_without_converting(tiny, tmp_path, monkeypatch):
    from parcelorient.detect import darknet
    from parcelorient.pipeline import preflight

    cfg, weights = tiny
    short = tmp_path / "short.weights"
    short.write_bytes(weights.read_bytes()[:-8])
    with pytest.raises(ModelError, match="short"):
        darknet.check(cfg, short)
    with pytest.raises(ModelError, match="does not exist"):
        darknet.check(tmp_path / "none.cfg", weights)
    # a run's preflight checks both cameras' darknet files once and builds no network
    monkeypatch.setattr(darknet, "convert", lambda *a: pytest.fail("preflight converted the network"))
    config = Config(history=None, parcels=None).with_detector(DetectorKind.DARKNET, str(cfg), str(weights))
    assert preflight(config) == {View.TOP: None, View.SIDE: None}
