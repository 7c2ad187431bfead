from pathlib import Path

import pytest

from sphles.config import ConfigError, load_config, parse_value, schema_markdown

ROOT = Path(__file__).resolve().parents[1]
#: docs/configuration.md: the generated option table above this line, the measured effects
#: (hand-written) below it.
EFFECTS_MARKER = ("<!-- measured effects: hand-written below this line; the table above is "
                  "generated (tests/test_config.py) -->")


@pytest.mark.parametrize("path", sorted(str(p) for p in (ROOT / "examples").rglob("*.toml")
                                         if p.parent.name != "studies"))
def test_examples_are_valid(path):
    load_config(path)
    # (the study files are checked in tests/test_study.py)


def test_paper_example_holds_the_paper_values():
    c = load_config(ROOT / "examples" / "taylor_green_paper.toml")
    assert (c.fluid.c_s, c.fluid.rho_ref, c.fluid.p_ref, c.fluid.eta) == (5.0, 1.0, 6.25, 1e-4)
    assert (c.scheme.kernel, c.scheme.n_ngb, c.run.t_end) == ("wendland_c4", 128, 20.0)


def test_overrides_are_toml_values():
    assert parse_value("1.5") == 1.5 and parse_value("[0.0, 6.0]") == [0.0, 6.0]
    assert parse_value('"sigma"') == "sigma" and parse_value("sigma") == "sigma"
    assert parse_value("true") is True
    c = load_config(None, ["run.snapshot_times=[0.0,6.0]", "sfs.model=sigma", "case.n=8"])
    assert c.run.snapshot_times == [0.0, 6.0] and c.sfs.model == "sigma" and c.case.n == 8


def test_errors_name_the_key():
    with pytest.raises(ConfigError, match="case.n"):
        load_config(None, ["case.n=2"])
    with pytest.raises(ConfigError, match="unknown key scheme.kernal"):
        load_config(None, ["scheme.kernal=\"wendland_c4\""])
    with pytest.raises(ConfigError, match="scheme.n_ngb"):
        load_config(None, ["scheme.kernel=\"cubic_spline\"", "scheme.n_ngb=200"])


def test_round_trip_and_docs():
    c = load_config(None, ["case.n=12", "sfs.model=sigma", "sfs.filter_width=0.5"])
    import tomllib
    assert load_config(None).replace([]).to_dict() == load_config(None).to_dict()
    d = tomllib.loads(c.to_toml())
    assert d["case"]["n"] == 12 and d["sfs"]["filter_width"] == 0.5
    md = schema_markdown()
    assert "| `n_ngb` |" in md and "| `filter_width` |" in md
    generated, _, effects = (ROOT / "docs" / "configuration.md").read_text().partition(
        EFFECTS_MARKER)
    assert generated.strip() == md.strip(), (
        "docs/configuration.md is not the option table of sphles.config.SCHEMA: "
        "regenerate it with `python tests/test_config.py` (keeps the measured effects)")
    assert "| `scheme.upwind_switch` |" in effects, "the measured-effects table is missing"


def test_upwind_threshold_range():
    """The jump switch's threshold may exceed 1 (a weaker switch), up to 10."""
    assert load_config(None, ["scheme.upwind_threshold=4.0"]).scheme.upwind_threshold == 4.0
    with pytest.raises(ConfigError, match="scheme.upwind_threshold"):
        load_config(None, ["scheme.upwind_threshold=11.0"])
    with pytest.raises(ConfigError, match="scheme.upwind_threshold"):
        load_config(None, ["scheme.upwind_threshold=0.0"])


def write_configuration_md():
    """Rewrite the generated part of docs/configuration.md (above EFFECTS_MARKER) from
    sphles.config.SCHEMA and keep the hand-written measured effects below it."""
    path = ROOT / "docs" / "configuration.md"
    _, marker, effects = path.read_text().partition(EFFECTS_MARKER)
    path.write_text(schema_markdown().rstrip("\n") + "\n\n" + marker + effects)


if __name__ == "__main__":
    write_configuration_md()
