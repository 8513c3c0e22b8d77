"""`parcelorient train`: a YOLO model trained offline on a dataset (e.g. `dataset export`), exported to ONNX.

Needs the `train` extra (Ultralytics with PyTorch); the runtime never imports it. Everything is
kept off the network (measured on this project's build machine): Ultralytics' settings live in a
folder of the run (`YOLO_CONFIG_DIR`) with sync and every integration off, `YOLO_OFFLINE` is set,
the font it looks for is a copy of matplotlib's DejaVu Sans, and the model is built from its
YAML (`--model yolo11n-obb`: from scratch) or loaded from a local checkpoint (`--model FILE.pt`),
never fetched. Both CPU cores are used (Ultralytics would use one).
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from parcelorient.datasets import DatasetError

# Ultralytics without its dependencies: it asks for opencv-python, which would overwrite opencv-python-headless
INSTALL = ("pip install 'parcelorient[train]' && pip install --no-deps 'ultralytics>=8.3,<8.5' "
           "(make setup-train does both)")
ARCHITECTURES = ("yolo11n-obb", "yolo11s-obb", "yolo11n", "yolo11s", "yolov8n-obb", "yolov8n")


class TrainingError(ValueError):
    """Training cannot start or finish as asked; the message says why and what to do."""


@dataclass(frozen=True, slots=True)
class TrainResult:
    weights: Path  # best.pt
    onnx: Path
    epochs: int
    seconds: float
    metrics: dict[str, float]


def _offline(config_dir: Path) -> None:
    """Ultralytics' environment for a run that touches no network: set before it is imported."""
    config_dir.mkdir(parents=True, exist_ok=True)
    os.environ["YOLO_CONFIG_DIR"] = str(config_dir)
    os.environ["YOLO_OFFLINE"] = "1"
    os.environ.setdefault("YOLO_VERBOSE", "True")
    font_dir = config_dir / "Ultralytics"
    font_dir.mkdir(parents=True, exist_ok=True)
    font = font_dir / "Arial.ttf"
    if not font.exists():
        try:
            import matplotlib
        except ModuleNotFoundError:
            raise TrainingError(f"the train extra is incomplete (matplotlib); {INSTALL}") from None
        shutil.copy(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf", font)


def _import_ultralytics(config_dir: Path):
    _offline(config_dir)
    try:
        import ultralytics
        from ultralytics.utils import SETTINGS, torch_utils
    except ModuleNotFoundError as e:
        raise TrainingError(f"training needs the train extra ({e.name} is missing): {INSTALL}") from None
    off = {k: False for k in ("sync", "clearml", "comet", "dvc", "mlflow", "raytune", "tensorboard", "wandb", "neptune",
                              "vscode_msg", "openvino_msg") if k in SETTINGS}
    SETTINGS.update({**off, "datasets_dir": str(config_dir / "datasets"), "weights_dir": str(config_dir / "weights"),
                     "runs_dir": str(config_dir / "runs")})
    torch_utils.NUM_THREADS = max(1, os.cpu_count() or 1)
    return ultralytics


def _check_data(data: Path) -> Path:
    yaml = data / "data.yaml" if data.is_dir() else data
    if not yaml.is_file():
        raise DatasetError(f"{data} holds no data.yaml; make one with `parcelorient dataset export --out {data}`")
    return yaml


def train(data: Path, out: Path, model: str = "yolo11n-obb", epochs: int = 30, imgsz: int = 320, batch: int = 16,
          patience: int = 0, seed: int = 0, max_steps: int = 0) -> TrainResult:
    """Train, validate and export to ONNX (opset 17, fixed input imgsz x imgsz). `max_steps` > 0 stops
    each epoch after that many batches' worth of images (a smoke run)."""
    yaml = _check_data(data)
    if epochs < 1 or imgsz < 32 or imgsz % 32 or batch < 1:
        raise TrainingError("--epochs must be >= 1, --imgsz a multiple of 32, --batch >= 1")
    source = Path(model)
    if model not in ARCHITECTURES and not source.is_file():
        raise TrainingError(f"--model {model} is neither one of {', '.join(ARCHITECTURES)} (trained from scratch) "
                            "nor a local checkpoint file")
    out = out.resolve()
    ultralytics = _import_ultralytics(out / "settings")
    import torch

    torch.set_num_threads(max(1, os.cpu_count() or 1))
    yolo = ultralytics.YOLO(f"{model}.yaml" if model in ARCHITECTURES else str(source))
    started = time.perf_counter()
    yolo.train(data=str(yaml), epochs=epochs, imgsz=imgsz, batch=batch, device="cpu", workers=0,
               pretrained=model not in ARCHITECTURES,  # a checkpoint's own weights; else from scratch
               amp=False, plots=False, project=str(out), name="run", exist_ok=True, seed=seed, deterministic=True,
               patience=patience or epochs, verbose=True, val=True, cache=False,
               **({"fraction": min(1.0, max_steps * batch / max(1, _count_train(yaml)))} if max_steps else {}))
    seconds = time.perf_counter() - started
    run = out / "run"
    best = run / "weights" / "best.pt"
    if not best.is_file():
        best = run / "weights" / "last.pt"
    if not best.is_file():
        raise TrainingError(f"training ended without weights in {run / 'weights'}")
    results = getattr(yolo.trainer, "metrics", None)
    metrics = ({k: float(v) for k, v in results.items() if isinstance(v, (int, float))}
               if isinstance(results, dict) else {})
    trained = ultralytics.YOLO(str(best))
    onnx_path = Path(trained.export(format="onnx", imgsz=imgsz, opset=17, simplify=True, dynamic=False, device="cpu"))
    return TrainResult(best, onnx_path, epochs, seconds, metrics)


def _count_train(yaml: Path) -> int:
    images = yaml.parent / "images" / "train"
    return sum(1 for _ in images.glob("*.jpg")) if images.is_dir() else 0
