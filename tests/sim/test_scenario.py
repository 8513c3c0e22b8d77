import pytest

from parcelorient.sim.scenario import BUILTIN_DIR, ScenarioError, load_scenario


def test_every_builtin_scenario_loads():
    names = sorted(BUILTIN_DIR.rglob("*.toml"))
    assert len(names) >= 30
    for p in names:
        load_scenario(p)


def test_a_scenario_overrides_its_base(tmp_path):
    (tmp_path / "base.toml").write_text('seed = 4\n[parcels]\nsizes = ["small"]\ncount_in_view = 2\n')
    (tmp_path / "one.toml").write_text('base = "base.toml"\n[parcels]\ncount_in_view = 3\n'
                                       '[belt]\nspeed_mm_s = "high"\n')
    s = load_scenario(tmp_path / "one.toml")
    assert (s.seed, s.parcels.sizes, s.parcels.count_in_view, s.belt.speed_mm_s) == (4, ("small",), 3, 2000.0)


def test_builtin_names_resolve():
    assert load_scenario("lab/light_bright").scene.light == "bright"
    assert load_scenario("field/speed_slow").belt.speed_mm_s == 300.0


@pytest.mark.parametrize("text,words", [
    ("[parcels]\nsizes = [\"huge\"]", "parcels.sizes"),
    ("[parcels]\ncount_in_view = 11", "count_in_view"),
    ("[belt]\nspeed_mm_s = \"warp\"", "belt.speed_mm_s"),
    ("[belt]\nspeed_mm_s = -1", "belt.speed_mm_s"),
    ("[scene]\nlight = \"disco\"", "scene.light"),
    ("[scene]\nfog = 1", "unknown key scene.fog"),
    ("[weather]\nrain = 1", "unknown section"),
    ("seed = \"x\"", "seed"),
    ("this is not toml", "not valid TOML"),
    ("base = \"base.toml\"", "includes itself"),
])
def test_bad_scenarios_say_what_is_wrong(tmp_path, text, words):
    p = tmp_path / "base.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=words):
        load_scenario(p)


def test_a_missing_scenario_names_the_builtins():
    with pytest.raises(ScenarioError, match="built-in"):
        load_scenario("no/such/scenario")
