"""report.md with PNG plots in the spirit of the thesis's figures, from the evaluation's JSON result.

Per suite (lab, field, and any folder of the user's own scenarios): Good/Medium/Bad per parameter
(thesis Figs 6.2, 6.10), angle spread and MAPE per parameter (6.4, 6.11), actual against detected
arrow positions and directions (6.5, 6.12), confusion matrices (6.6, 6.13), detection MAPE per
parameter (6.7, 6.14); then the accuracy summary beside the thesis's Table 7.1 (6.8, 6.15).
Needs matplotlib (the `eval` extra).
"""

from __future__ import annotations

from pathlib import Path

from parcelorient.evaluate import EvaluationError
from parcelorient.evaluate.thesis import ARROW_DIRECTION, ARROW_POSITION, TABLE_7_1

TARGETS = {"detection precision": 0.99, "detection recall": 0.99, "angle within 5 deg": 0.98,
           "arrow position": 0.97, "arrow direction": 0.97, "good": 0.95}
GRADE_COLOURS = {"good": "#2e7d32", "medium": "#f9a825", "bad": "#c62828"}
METHOD_COLOURS = {"default": "#1565c0", "thesis": "#ef6c00"}


def require_matplotlib() -> None:
    """Raise EvaluationError, saying what to install, when matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise EvaluationError("--report needs matplotlib: pip install 'parcelorient[eval]'") from None


def _plt():
    require_matplotlib()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def _deg(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def target_rows(f: dict) -> dict[str, float | None]:
    """The figures the issue sets targets for, from one figures dict."""
    return {"detection precision": f["detection"]["precision"], "detection recall": f["detection"]["recall"],
            "angle within 5 deg": f["angle"]["within_5deg"], "arrow position": f["arrow"]["position_accuracy"],
            "arrow direction": f["arrow"]["direction_accuracy"], "good": f["good"]}


def shortfalls(f: dict) -> list[str]:
    """The targets a figures dict misses, as 'name 93.1% < 97%'."""
    out = []
    for name, value in target_rows(f).items():
        if value is not None and value < TARGETS[name]:
            out.append(f"{name} {_pct(value)}% < {TARGETS[name] * 100:.0f}%")
    return out


def write_report(result: dict, out: Path) -> Path:
    """Write out/report.md and its PNGs; returns the path of report.md."""
    plt = _plt()
    out.mkdir(parents=True, exist_ok=True)
    per_method = result.get("per_method", {})
    lines = ["# parcelorient evaluation report", ""]
    run = result.get("run", {})
    if per_method:
        seed = run["seed"] if run["seed"] is not None else "of each scenario"
        lines += [f"Simulated conveyor: {len(run['scenarios'])} scenarios, {run['groups_per_scenario']} passages each "
                  f"({run['passages']} in all), every frame through the line of each method (tracked), "
                  f"{run['judged_frames']} pairs of frames judged (one every {run['step_mm']:.0f} mm of belt), "
                  f"seed {seed}, methods {', '.join(run['methods'])}; {run['elapsed_s']} s.", ""]
        lines += _summary_table(per_method)
        _accuracy_plot(plt, per_method, out / "accuracy.png")
        lines += ["![accuracy summary beside the thesis's Table 7.1](accuracy.png)", ""]
        for suite in _suites_of(per_method):
            lines += _suite_section(plt, suite, {m: f["per_suite"][suite] for m, f in per_method.items()
                                                 if suite in f["per_suite"]}, out)
    for method, f in result.get("per_parcel", {}).items():
        lines += _parcel_section(plt, method, f, run.get("groups_per_scenario"), out)
    if "dataset" in result:
        lines += _dataset_section(result["dataset"])
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _summary_table(per_method: dict) -> list[str]:
    methods = list(per_method)
    head = "| | " + " | ".join(f"{_label(m)}, {s}" for m in methods for s in _suites_of(per_method)) + \
           " | thesis published, lab | published, field | published, final |"
    lines = ["## Accuracy (thesis Table 7.1)", "",
             "Stage accuracies in percent: detection = TP / (TP + FP + FN) on the "
             "top camera, angle = share within 5 degrees, arrow = share with position and direction right; "
             "overall = their mean, as in the thesis; good = the strict end-to-end share.", "",
             head, "|" + "---|" * (1 + len(methods) * len(_suites_of(per_method)) + 3)]
    for key, label in (("detection", "parcel detection"), ("angle", "angle"), ("arrow", "arrow"),
                       ("overall", "overall"), ("good", "good (end to end)")):
        cells = []
        for m in methods:
            for s in _suites_of(per_method):
                f = per_method[m]["per_suite"].get(s)
                cells.append("-" if f is None else _pct(f["stages"][key] if key in f["stages"] else f[key]))
        thesis = [_pct(TABLE_7_1[t][key]) if key in TABLE_7_1[t] else "-" for t in ("lab", "field", "final")]
        lines.append(f"| {label} | " + " | ".join(cells + thesis) + " |")
    return lines + [""]


def _suites_of(per_method: dict) -> list[str]:
    """lab, field, then the user's own, as the thesis orders its tests."""
    order = {"lab": 0, "field": 1}
    return sorted({s for f in per_method.values() for s in f["per_suite"]}, key=lambda s: (order.get(s, 2), s))


def _label(method: str) -> str:
    return "ours" if method == "default" else "thesis method, here"


def _accuracy_plot(plt, per_method: dict, path: Path) -> None:
    suites = _suites_of(per_method)
    keys = ("detection", "angle", "arrow", "overall")
    fig, axes = plt.subplots(1, len(suites), figsize=(5.5 * len(suites), 3.8), squeeze=False)
    for ax, suite in zip(axes[0], suites, strict=True):
        series = {m: [f["per_suite"][suite]["stages"].get(k, f["per_suite"][suite].get(k)) or 0.0 for k in keys]
                  for m, f in per_method.items() if suite in f["per_suite"]}
        if suite in TABLE_7_1:
            series["thesis, published"] = [TABLE_7_1[suite][k] for k in keys]
        width = 0.8 / len(series)
        for i, (name, values) in enumerate(series.items()):
            xs = [k + i * width for k in range(len(keys))]
            ax.bar(xs, [100 * v for v in values], width, label=name, color=METHOD_COLOURS.get(name, "#9e9e9e"))
        ax.set_xticks([k + 0.4 - width / 2 for k in range(len(keys))], keys)
        ax.set_ylim(0, 105)
        ax.set_ylabel("accuracy, %")
        ax.set_title(f"{suite} suite")
        ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _suite_section(plt, suite: str, per_method: dict, out: Path) -> list[str]:
    lines = [f"## {suite} suite", ""]
    methods = list(per_method)
    buckets = sorted({b for f in per_method.values() for b in f["per_bucket"]})
    head = ("| bucket | method | detection P / R | angle within 5 / MAE deg | arrow pos / dir | good / medium / bad "
            "| below target |")
    lines += [head, "|---|---|---|---|---|---|---|"]
    for b in buckets:
        for m in methods:
            f = per_method[m]["per_bucket"].get(b)
            if f is None:
                continue
            d, a, r = f["detection"], f["angle"], f["arrow"]
            miss = ", ".join(shortfalls(f)) if m == "default" else ""
            if f["parcels"] == 0:
                miss = "no parcel wholly in the top camera's view: only detection and per-camera arrows judged"
            lines.append(f"| {b} | {m} | {_pct(d['precision'])} / {_pct(d['recall'])} | {_pct(a['within_5deg'])} / "
                         f"{_deg(a['mae_deg'])} | {_pct(r['position_accuracy'])} / "
                         f"{_pct(r['direction_accuracy'])} | {_pct(f['good'])} / {_pct(f['medium'])} / "
                         f"{_pct(f['bad'])} | {miss} |")
    lines.append("")
    lines += _arrow_classes_table(suite, per_method)
    stem = suite.replace("/", "_")
    plots = [(_grades_plot, "grades", "Good / Medium / Bad per parameter (thesis Figs 6.2, 6.10)"),
             (_angle_plot, "angle", "Angle: spread of detected and actual angles, and MAPE (Figs 6.4, 6.11)"),
             (_arrow_counts_plot, "arrows",
              "Arrows: actual against detected positions and directions (Figs 6.5, 6.12)"),
             (_confusion_plot, "confusion", "Arrow confusion matrices (Figs 6.6, 6.13)"),
             (_detection_mape_plot, "detection_mape", "Detection confidence MAPE per parameter (Figs 6.7, 6.14)")]
    for draw, name, caption in plots:
        file = f"{stem}_{name}.png"
        draw(plt, per_method, buckets, out / file)
        lines += [f"![{caption}]({file})", "", f"*{caption}.*", ""]
    return lines


def _arrow_classes_table(suite: str, per_method: dict) -> list[str]:
    """Precision / recall per arrow class, each method beside the thesis's published values."""
    published = {"position": ARROW_POSITION.get(suite), "direction": ARROW_DIRECTION.get(suite)}
    cols = [_label(m) for m in per_method] + (["thesis, published"] if published["position"] else [])
    lines = ["Arrow classes, precision / recall (thesis Figs 6.6, 6.13):", "",
             "| class | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for which in ("position", "direction"):
        labels = next(iter(per_method.values()))["arrow"][f"{which}_confusion"]["labels"]
        for label in labels:
            cells = []
            for f in per_method.values():
                c = f["arrow"][f"{which}_confusion"]
                cells.append(f"{_pct(c['precision'][label])} / {_pct(c['recall'][label])}")
            pub = published[which]
            if pub:
                key = label.lower()
                cells.append(f"{_pct(pub['precision'].get(key))} / {_pct(pub['recall'].get(key))}")
            lines.append(f"| {which} {label} | " + " | ".join(cells) + " |")
    return lines + [""]


def _bucket_axis(ax, buckets: list[str]) -> None:
    ax.set_xticks(range(len(buckets)), buckets, rotation=35, ha="right", fontsize=8)


def _grades_plot(plt, per_method: dict, buckets: list[str], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(buckets) * len(per_method)), 4))
    width = 0.8 / len(per_method)
    for i, (m, f) in enumerate(per_method.items()):
        bottom = [0.0] * len(buckets)
        xs = [k + i * width for k in range(len(buckets))]
        for g in ("good", "medium", "bad"):
            values = [100 * (f["per_bucket"].get(b, {}).get(g) or 0.0) for b in buckets]
            ax.bar(xs, values, width * 0.95, bottom=bottom, color=GRADE_COLOURS[g], edgecolor="white",
                   label=g if i == 0 else None, hatch=None if m == "default" else "//")
            bottom = [a + v for a, v in zip(bottom, values, strict=True)]
    ax.set_xticks([k + 0.4 - width / 2 for k in range(len(buckets))], buckets, rotation=35, ha="right", fontsize=8)
    ax.set_ylabel("% of parcels")
    ax.set_title("good / medium / bad: "
                 + ", ".join(f"{m}{' (hatched)' if m != 'default' else ''}" for m in per_method))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _angle_plot(plt, per_method: dict, buckets: list[str], path: Path) -> None:
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4))
    width = 0.8 / (len(per_method) + 1)
    first = next(iter(per_method.values()))
    actual_std = [first["per_bucket"].get(b, {}).get("angle", {}).get("actual_std_deg") or 0 for b in buckets]
    left.bar([k for k in range(len(buckets))], actual_std, width, label="actual", color="#757575")
    for i, (m, f) in enumerate(per_method.items(), start=1):
        xs = [k + i * width for k in range(len(buckets))]
        left.bar(xs, [f["per_bucket"].get(b, {}).get("angle", {}).get("std_deg") or 0 for b in buckets], width,
                 label=f"detected, {m}", color=METHOD_COLOURS.get(m))
        right.bar([k + (i - 1) * 0.4 for k in range(len(buckets))],
                  [100 * (f["per_bucket"].get(b, {}).get("angle", {}).get("mape") or 0) for b in buckets], 0.4,
                  label=m, color=METHOD_COLOURS.get(m))
    left.set_ylabel("standard deviation of the angle, deg")
    right.set_ylabel("angle MAPE, %")
    for ax in (left, right):
        _bucket_axis(ax, buckets)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _totals(f: dict, which: str) -> tuple[list[str], list[int], list[int]]:
    c = f["arrow"][f"{which}_confusion"]
    labels, counts = c["labels"], c["counts"]
    actual = [sum(row) for row in counts]
    detected = [sum(counts[t][p] for t in range(len(labels))) for p in range(len(labels))]
    return labels, actual, detected


def _arrow_counts_plot(plt, per_method: dict, buckets: list[str], path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, which in zip(axes, ("position", "direction"), strict=True):
        labels, actual, _ = _totals(next(iter(per_method.values())), which)
        width = 0.8 / (len(per_method) + 1)
        ax.bar(range(len(labels)), actual, width, label="actual", color="#757575")
        for i, (m, f) in enumerate(per_method.items(), start=1):
            ax.bar([k + i * width for k in range(len(labels))], _totals(f, which)[2], width, label=f"detected, {m}",
                   color=METHOD_COLOURS.get(m))
        ax.set_xticks([k + 0.4 - width / 2 for k in range(len(labels))], labels)
        ax.set_ylabel("parcels")
        ax.set_title(f"arrow {which}")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _confusion_plot(plt, per_method: dict, buckets: list[str], path: Path) -> None:
    fig, axes = plt.subplots(len(per_method), 2, figsize=(10, 4.2 * len(per_method)), squeeze=False)
    for row, (m, f) in zip(axes, per_method.items(), strict=True):
        for ax, which in zip(row, ("position", "direction"), strict=True):
            c = f["arrow"][f"{which}_confusion"]
            labels, counts = c["labels"], c["counts"]
            ax.imshow(counts, cmap="Blues")
            for t in range(len(labels)):
                for p in range(len(labels)):
                    ax.text(p, t, str(counts[t][p]), ha="center", va="center", fontsize=9)
            ax.set_xticks(range(len(labels)), labels)
            ax.set_yticks(range(len(labels)), labels)
            ax.set_xlabel("detected")
            ax.set_ylabel("actual")
            ax.set_title(f"{m}: arrow {which}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _detection_mape_plot(plt, per_method: dict, buckets: list[str], path: Path) -> None:
    fig, ax = plt.subplots(figsize=(max(6, 0.7 * len(buckets)), 3.8))
    width = 0.8 / len(per_method)
    for i, (m, f) in enumerate(per_method.items()):
        ax.bar([k + i * width for k in range(len(buckets))],
               [100 * (f["per_bucket"].get(b, {}).get("detection", {}).get("mape") or 0) for b in buckets], width,
               label=m, color=METHOD_COLOURS.get(m))
    ax.set_xticks([k + 0.4 - width / 2 for k in range(len(buckets))], buckets, rotation=35, ha="right", fontsize=8)
    ax.set_ylabel("detection confidence MAPE, %")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _dataset_section(dataset: dict) -> list[str]:
    lines = ["## Labelled real images", "", f"Dataset `{dataset['path']}`: {dataset['images']} labelled images, "
             f"{dataset['crops']} arrow crops.", "", "| method | detection P / R | angle within 5 / MAE deg | "
             "arrows on crops (accuracy, n) |", "|---|---|---|---|"]
    for m, f in dataset["per_method"].items():
        d, a, r = f["detection"], f["angle"], f["arrow"]
        lines.append(f"| {m} | {_pct(d['precision'])} / {_pct(d['recall'])} | {_pct(a['within_5deg'])} / "
                     f"{_deg(a['mae_deg'])} | {_pct(r['accuracy'])}, {r['n']} |")
    return lines + [""]


PARCEL_COLUMNS = (("parcels", "parcels", str), ("missed", "missed", str), ("duplicated", "duplicated", str),
                  ("id switches", "id_switches", str), ("spurious", "spurious", str),
                  ("top/side association", "association_accuracy", _pct), ("record right", "record_accuracy", _pct),
                  ("angle within 5 deg", "angle_within_5deg", _pct), ("up claims right", "up_claims_right", _pct),
                  ("Unknown", "unknown", _pct), ("truth Unknown", "unknown_expected", _pct))


def _parcel_section(plt, method: str, f: dict, groups: int | None, out: Path) -> list[str]:
    """Per-parcel figures (tracking and records) per suite and bucket, with a plot of the records right."""
    head = "| | " + " | ".join(name for name, _, _ in PARCEL_COLUMNS) + " |"
    lines = [f"## Per parcel ({_label(method)}): {groups} passages per scenario, every frame", "",
             head, "|" + "---|" * (len(PARCEL_COLUMNS) + 1)]
    rows = [("**all**", f)] + [(f"**{suite}**", g) for suite, g in sorted(f["per_suite"].items())]
    rows += [(f"{suite}: {b}", v) for suite, g in sorted(f["per_suite"].items()) for b, v in g["per_bucket"].items()]
    for name, g in rows:
        cells = ("-" if g.get(k) is None else (fmt(g[k]) if fmt is not str else str(g[k]))
                 for _, k, fmt in PARCEL_COLUMNS)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    buckets = [(f"{suite}: {b}", v) for suite, g in sorted(f["per_suite"].items()) for b, v in g["per_bucket"].items()
               if v["parcels"]]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(buckets)), 3.8))
    ax.bar(range(len(buckets)), [v["record_accuracy"] or 0.0 for _, v in buckets], color="#4c72b0")
    ax.axhline(0.99, color="#c44e52", linestyle="--", linewidth=1, label="target 99%")
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("records right")
    _bucket_axis(ax, [b for b, _ in buckets])
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"parcels_{method}.png", dpi=110)
    plt.close(fig)
    return lines + ["", f"![per-parcel records right per bucket](parcels_{method}.png)", ""]
