import enum
import re
import tomllib
from dataclasses import fields
from pathlib import Path

import pytest

from parcelorient.cli import main
from parcelorient.config import DEFAULT_TOML, CameraConfig, Config, ConfigError, config_from_dict, load_config
from parcelorient.config_doc import config_markdown
from parcelorient.config_keys import Key, NotAKey, Section, entry_name, key_fields, section_fields, spec_of, toml_name
from parcelorient.detect.base import DetectorKind
from parcelorient.sources.base import SourceKind
from parcelorient.types import ArrowPosition, Face, Method, View


def test_the_printed_defaults_are_the_defaults(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(DEFAULT_TOML)
    c = load_config(p)
    assert c.source is SourceKind.SIM and c.method is Method.DEFAULT
    assert c.cameras[View.SIDE].arrow_position is ArrowPosition.SIDE and not c.cameras[View.SIDE].measure_angle
    assert c.cameras[View.TOP].face is Face.HORIZONTAL and c.cameras[View.SIDE].face is Face.VERTICAL


def test_values_are_read():
    c = config_from_dict({"method": "thesis", "cameras": {"top": {"roi": [[0, 0], [10, 0], [10, 10]], "serial": "123"}},
                          "detect": {"min_height_mm": 40}, "measure": {"reread_every": 2},
                          "angle_types": {"acute": [[50, 80]], "right": [[80, 100]]}})
    assert c.method is Method.THESIS and c.cameras[View.TOP].roi == ((0, 0), (10, 0), (10, 10))
    assert c.measure.reread_every == 2
    assert c.detect.min_height_mm == 40.0 and c.angle_types.classify(82.0).value == "Right"


@pytest.mark.parametrize("data,words", [
    ({"source": "webcam"}, "source"),
    ({"method": "magic"}, "method"),
    ({"duration_s": -1}, "duration_s"),
    ({"duration_s": "long"}, "duration_s"),
    ({"realtime": "yes"}, "realtime"),
    ({"cameras": {"front": {}}}, "cameras.front"),
    ({"cameras": {"top": {"roi": [[0, 0], [1, 1]]}}}, "cameras.top.roi"),
    ({"cameras": {"top": {"face": "diagonal"}}}, "face"),
    ({"cameras": {"side": {"arrow_position": "front"}}}, "arrow_position"),
    ({"cameras": {"top": {"eye_mm": [0, 0, 1000]}}}, "eye_mm"),
    ({"detect": {"scale": 9}}, "scale"),
    ({"detect": {"cell_mm": 0.5}}, "detect.cell_mm"),
    ({"detect": {"scale": 2.5}}, "detect.scale"),
    ({"detect": {"min_height_mm": 2000}}, "min_height"),
    ({"angle_types": {"obtuse": [[130, 100]]}}, "angle range"),
    ({"angle_types": {"reflex": [[180, 360]]}}, "angle_types.reflex"),
    ({"angle_types": {"right": [[80, 100]]}}, "overlap"),
    ({"thesis": {"hsv_lower": [0, 0]}}, "hsv_lower"),
    ({"queue": {"size": 0}}, "queue.size"),
    ({"measure": {"reread_every": 0}}, "measure.reread_every"),
    ({"measure": {"max_belt_speed_m_s": 0}}, "measure.max_belt_speed_m_s"),
    ({"measure": {"smallest_mark_mm": 0}}, "measure.smallest_mark_mm"),
    ({"measure": {"smallest_mark_mm": float("nan")}}, "measure.smallest_mark_mm"),
    ({"queue": {"policy": "drop-newest"}}, "queue.policy"),
    ({"track": {"belt_speed_m_s": -1.0}}, "track.belt_speed_m_s"),
    ({"track": {"gate_mm": 0.0}}, "gate_mm"),
    ({"track": {"min_observations": 0}}, "min_observations"),
    ({"track": {"max_speed_mm_s": 1.0}}, "unknown key track.max_speed_mm_s"),
    ({"colour": "red"}, "unknown key"),
    ({"dashboard": {"port": 70000}}, "dashboard.port"),
    ({"dashboard": {"port": "8000"}}, "dashboard.port"),
    ({"dashboard": {"token": "short"}}, "dashboard.token"),
    ({"dashboard": {"token": "with a space"}}, "dashboard.token"),
    ({"dashboard": {"frames_per_s": 0.0}}, "dashboard.frames_per_s"),
    ({"dashboard": {"width": 100}}, "dashboard.width"),
    ({"dashboard": {"host": ""}}, "dashboard.host"),
    ({"dashboard": {"allowed_hosts": "line3"}}, "dashboard.allowed_hosts"),
    ({"dashboard": {"tls": True}}, "unknown key dashboard.tls"),
])
def test_bad_values_are_refused_with_the_key(data, words):
    with pytest.raises(ConfigError, match=words):
        config_from_dict(data)


@pytest.mark.parametrize("text", ["source = ", "[detect]\nscale = -2", "method = 'x'"])
def test_the_cli_turns_a_bad_config_into_one_line(tmp_path, capsys, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    assert main(["run", "--config", str(p), "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("parcelorient: ") and "Traceback" not in err[0]


def test_a_missing_config_file_says_how_to_make_one(capsys):
    assert main(["config", "--check", "/nonexistent/parcelorient.toml"]) == 2
    assert "parcelorient config" in capsys.readouterr().err


@pytest.mark.parametrize("data,words", [
    ({"cameras": {"top": {"detector": "yolo9"}}}, "cameras.top.detector"),
    ({"cameras": {"side": {"detector": "onnx"}}}, "cameras.side.model"),
    ({"cameras": {"top": {"detector": "darknet", "model": "y.cfg"}}}, "cameras.top.weights"),
    ({"model": {"provider": "tpu"}}, "provider"),
    ({"model": {"imgsz": 100}}, "imgsz"),
    ({"model": {"score_threshold": 1.5}}, "score_threshold"),
])
def test_bad_detector_settings_are_refused(data, words):
    with pytest.raises(ConfigError, match=words):
        config_from_dict(data)


def test_with_detector_sets_both_cameras():
    c = Config().with_detector(DetectorKind.ONNX, "m.onnx")
    assert all(cam.detector is DetectorKind.ONNX and cam.model == "m.onnx" for cam in c.cameras.values())
    assert Config().with_detector(None) == Config()


def test_the_track_section_gives_the_tracker_its_settings_in_mm():
    c = config_from_dict({"track": {"belt_speed_m_s": 2.0, "gate_mm": 80.0}, "measure": {"max_belt_speed_m_s": 3.0}})
    assert (c.tracking.belt_speed_mm_s, c.tracking.max_speed_mm_s, c.tracking.gate_mm) == (2000.0, 3000.0, 80.0)


# The dataclasses are the only place a key, its default and its meaning live: the printed TOML,
# docs/CONFIG.md and the loader are all made from their field metadata.

def _plain(value):
    """A default as tomllib reads it back."""
    if isinstance(value, enum.Enum):
        return value.value
    if value is None or isinstance(value, Path):
        return str(value or "")
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _tables(config):
    """(table name, defaults) for the top level ("") and every table of every section."""
    yield "", config
    for f, _ in section_fields(Config):
        value = getattr(config, f.name)
        if isinstance(value, dict):
            yield from ((f"{f.name}.{m.value}", t) for m, t in value.items())
        else:
            yield f.name, value


def _file_keys(table):
    """(name in the file, Key, default in the file's unit) of one table."""
    for f, spec in key_fields(type(table)):
        value = getattr(table, f.name)
        if spec.entries:
            yield from ((entry_name(m), spec, v) for m, v in value.items())
        else:
            yield toml_name(f), spec, spec.in_file(value)


def _section_classes():
    yield Config
    for f, _ in section_fields(Config):
        value = f.default_factory()
        yield type(next(iter(value.values()))) if isinstance(value, dict) else type(value)


def test_the_printed_toml_has_every_key_with_its_default():
    printed = tomllib.loads(DEFAULT_TOML)
    for name, table in _tables(Config()):
        section = printed
        for part in filter(None, name.split(".")):
            section = section[part]
        keys = list(_file_keys(table))
        assert {k for k in section if not isinstance(section[k], dict)} == {k for k, _, _ in keys}, name
        for k, _, default in keys:
            assert section[k] == _plain(default), f"{name}.{k}"


def test_the_printed_toml_loads_back_to_the_defaults():
    c = config_from_dict(tomllib.loads(DEFAULT_TOML))
    assert c == Config()
    assert c.cameras[View.SIDE] == CameraConfig(View.SIDE, face=Face.VERTICAL, measure_angle=False,
                                                arrow_position=ArrowPosition.SIDE)
    assert c.cameras[View.TOP] == CameraConfig(View.TOP)


@pytest.mark.parametrize("cls", list(_section_classes()), ids=lambda c: c.__name__)
def test_every_field_of_a_section_says_what_it_is(cls):
    for f in fields(cls):
        spec = spec_of(f)
        assert isinstance(spec, (Key, NotAKey, Section)), f"{cls.__name__}.{f.name} has no key(...) or not_a_key(...)"
        text = spec.why if isinstance(spec, NotAKey) else spec.doc
        assert text.strip() and "\n" not in text, f"{cls.__name__}.{f.name}"
        if isinstance(spec, Key) and isinstance(f.default, enum.Enum):
            allowed = [m.value for m in type(f.default) if m.value != "None"]
            assert all(v in spec.doc for v in allowed), f"{cls.__name__}.{f.name}: its doc names {allowed}"


@pytest.mark.parametrize("name", [name for name, _ in _tables(Config())], ids=lambda n: n or "top-level")
def test_an_unknown_key_is_refused_in_every_section(name):
    if not name:
        with pytest.raises(ConfigError, match="^unknown key 'no_such_key'; see `parcelorient config` for every key$"):
            config_from_dict({"no_such_key": 1})
        return
    data: dict = {}
    table = data
    for part in name.split("."):
        table = table.setdefault(part, {})
    table["no_such_key"] = 1
    with pytest.raises(ConfigError, match=rf"^unknown key {re.escape(name)}\.no_such_key; known: ") as e:
        config_from_dict(data)
    known = {k for k, _, _ in _file_keys(dict(_tables(Config()))[name])}
    assert set(str(e.value).split("known: ")[1].split(", ")) == known


@pytest.mark.parametrize("data", [
    {"config_path": "c.toml"},
    {"cameras": {"top": {"view": "side"}}},
    {"detect": {"face": "vertical"}},
    {"track": {"max_speed_mm_s": 1000.0}},
    {"track": {"belt_speed_mm_s": 1000.0}},
])
def test_fields_that_are_no_keys_are_refused(data):
    with pytest.raises(ConfigError, match="unknown key"):
        config_from_dict(data)


def test_docs_config_md_is_what_the_dataclasses_make():
    path = Path(__file__).resolve().parents[1] / "docs" / "CONFIG.md"
    assert path.read_text(encoding="utf-8") == config_markdown(), \
        "docs/CONFIG.md differs from the config dataclasses' metadata: run `make config-docs` and commit it"


def test_the_learned_mark_reader_runs_the_shipped_model_and_a_missing_one_stops_the_run_before_it_starts(
        tmp_path, capsys):
    from parcelorient.marks.reader import SHIPPED, MarkNet

    assert config_from_dict({"measure": {"reader": "learned"}}).measure.mark_model == ""
    assert MarkNet("").path == SHIPPED  # the shipped model, there in every install
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[measure]\nreader = "learned"\nmark_model = "{tmp_path / "gone.onnx"}"\n')
    history = tmp_path / "h.csv"
    assert main(["run", "--config", str(cfg), "--duration", "1", "--no-dashboard", "--history", str(history),
                 "--parcels", str(tmp_path / "p.csv")]) == 2
    assert "gone.onnx does not exist" in capsys.readouterr().err and not history.exists()
