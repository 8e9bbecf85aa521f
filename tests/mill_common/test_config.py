"""Tests for the strict YAML loader (mill_common.config)."""

import math
import time

import pytest
import yaml

from mill_common.config import (
    MAX_ALIAS_NODES,
    MAX_DEPTH,
    UNITS,
    ConfigError,
    GuardedLoader,
    Section,
    YamlLimitError,
    check_number,
    load_yaml,
    parse_yaml,
)


def sec(text: str, where: str = "t.yaml") -> Section:
    return parse_yaml(text, where)


# -- YAML 1.2 numbers ---------------------------------------------------------------

def test_exponent_without_dot_is_float():
    # PyYAML's YAML 1.1 resolver reads these as strings; ours must not.
    assert yaml.safe_load("a: 1e-8")["a"] == "1e-8"
    s = sec("a: 1e-8\nb: 5E3\nc: 1.5e3\nd: -2e-3\ne: +4e2\nf: 1.0\ng: 7\nh: .5\n")
    assert s.data == {"a": 1e-8, "b": 5000.0, "c": 1500.0, "d": -0.002, "e": 400.0,
                      "f": 1.0, "g": 7, "h": 0.5}
    assert isinstance(s.data["a"], float) and isinstance(s.data["g"], int)
    assert s.number("a") == 1e-8


def test_plain_strings_stay_strings():
    s = sec("a: e5\nb: 1e\nc: 1.2.3\nd: '1e-8'\n")
    assert s.data == {"a": "e5", "b": "1e", "c": "1.2.3", "d": "1e-8"}
    with pytest.raises(ConfigError, match=r"t\.yaml\.d: expected a number, got str '1e-8'"):
        s.number("d")


# -- unknown keys ---------------------------------------------------------------------

def test_unknown_key_did_you_mean():
    s = sec("rate_hz: 1000\nduraton_s: 3\n")
    s.number("rate_hz")
    s.quantity("duration", "time", default=None)
    with pytest.raises(ConfigError, match=r"^t\.yaml\.duraton_s: unknown key "
                                          r"\(did you mean 'duration_s'\?\)$"):
        s.finish()


def test_unknown_key_lists_expected_when_no_close_match():
    s = sec("rate_hz: 1000\nzzzz: 3\n")
    s.number("rate_hz")
    with pytest.raises(ConfigError, match=r"zzzz: unknown key \(expected one of: rate_hz\)"):
        s.finish()


def test_finish_passes_when_all_keys_read():
    s = sec("a: 1\nb_mm: 2\n")
    s.number("a")
    assert s.quantity("b", "length") == pytest.approx(0.002)
    s.finish()


def test_unknown_key_in_nested_section_named():
    s = sec("outer:\n  gain: 1\n  gian: 2\n")
    inner = s.section("outer")
    inner.number("gain")
    with pytest.raises(ConfigError, match=r"t\.yaml\.outer\.gian: unknown key "
                                          r"\(did you mean 'gain'\?\)"):
        inner.finish()


# -- quantities with units ------------------------------------------------------------

def test_quantities_converted_to_si():
    s = sec("diameter_mm: 5\nfeed_mm_min: 60\nfrequency_hz: 2\namp_um: 100\n"
            "phase_deg: 90\nt_ms: 5\nspeed_m_s: 0.25\nlimit_v: 10\n")
    assert s.quantity("diameter", "length") == pytest.approx(0.005, rel=1e-15)
    assert s.quantity("feed", "velocity") == pytest.approx(0.001, rel=1e-15)
    assert s.quantity("frequency", "angular_frequency") == pytest.approx(4 * math.pi, rel=1e-15)
    assert s.quantity("amp", "length") == pytest.approx(1e-4, rel=1e-15)
    assert s.quantity("phase", "angle") == pytest.approx(math.pi / 2, rel=1e-15)
    assert s.quantity("t", "time") == pytest.approx(0.005, rel=1e-15)
    assert s.quantity("speed", "velocity") == 0.25
    assert s.quantity("limit", "voltage") == 10.0
    s.finish()


def test_unit_table_factors():
    assert UNITS["length"]["nm"] == 1e-9
    assert UNITS["velocity"]["mm_min"] * 60 == pytest.approx(1e-3, rel=1e-15)
    assert UNITS["angular_frequency"]["hz"] == pytest.approx(2 * math.pi, rel=1e-15)


def test_quantity_list_converted():
    s = sec("offsets_um: [1, 2.5, -3]\n")
    assert s.quantities("offsets", "length", length=3) == pytest.approx([1e-6, 2.5e-6, -3e-6])
    with pytest.raises(ConfigError, match="expected 2 numbers, got 3"):
        sec("offsets_um: [1, 2.5, -3]\n").quantities("offsets", "length", length=2)


def test_key_without_unit_refused_with_hint():
    s = sec("diameter: 5\n")
    with pytest.raises(ConfigError) as exc:
        s.quantity("diameter", "length")
    msg = str(exc.value)
    assert msg.startswith("t.yaml.diameter: state the unit in the key, e.g. diameter_m")
    assert "diameter_mm" in msg and "diameter_um" in msg and "diameter_nm" in msg


def test_two_spellings_refused():
    s = sec("diameter_mm: 5\ndiameter_um: 5000\n")
    with pytest.raises(ConfigError, match="give diameter once, not as diameter_mm and diameter_um"):
        s.quantity("diameter", "length")


def test_missing_quantity_lists_spellings_and_default():
    with pytest.raises(ConfigError, match=r"t\.yaml\.feed: required key is missing "
                                          r"\(feed_m_s, feed_mm_s, feed_mm_min, feed_um_s\)"):
        sec("a: 1\n").quantity("feed", "velocity")
    assert sec("a: 1\n").quantity("feed", "velocity", default=0.5) == 0.5


def test_quantity_positive_and_optional():
    with pytest.raises(ConfigError, match=r"a_mm: must be > 0, got -3"):
        sec("a_mm: -3\n").quantity("a", "length", positive=True)
    with pytest.raises(ConfigError, match=r"a_mm: must be > 0, got 0"):
        sec("a_mm: 0\n").quantity("a", "length", positive=True)
    assert sec("a_mm: null\n").optional_quantity("a", "length") is None
    assert sec("x: 1\n").optional_quantity("a", "length") is None
    assert sec("a_um: 3\n").optional_quantity("a", "length") == pytest.approx(3e-6)


def test_wrong_unit_suffix_is_unknown_key():
    s = sec("diameter_in: 5\n")
    assert s.quantity("diameter", "length", default=None) is None
    with pytest.raises(ConfigError, match=r"diameter_in: unknown key \(did you mean 'diameter_"):
        s.finish()


# -- numbers --------------------------------------------------------------------------

@pytest.mark.parametrize("text,msg", [
    (".nan", "must be finite, got nan"),
    (".inf", "must be finite, got inf"),
    ("-.inf", "must be finite, got -inf"),
    ("true", "expected a number, got bool True"),
    ("false", "expected a number, got bool False"),
    ("null", "expected a number, got null None"),
    ("'3'", "expected a number, got str '3'"),
    ("[1, 2]", "expected a number, got list"),
])
def test_non_finite_and_non_numbers_refused(text, msg):
    with pytest.raises(ConfigError, match=f"^t.yaml.v: {msg}"):
        sec(f"v: {text}\n").number("v")


def test_nan_refused_in_quantity_and_list():
    with pytest.raises(ConfigError, match=r"a_mm: must be finite"):
        sec("a_mm: .nan\n").quantity("a", "length")
    with pytest.raises(ConfigError, match=r"v\[1\]: must be finite"):
        sec("v: [1, .inf]\n").numbers("v")
    with pytest.raises(ConfigError, match=r"v\[0\]: expected a number, got bool"):
        sec("v: [true]\n").numbers("v")


def test_number_bounds():
    s = sec("x: 5\n")
    assert s.number("x", min=5, max=5) == 5.0
    with pytest.raises(ConfigError, match="must be <= 4, got 5"):
        s.number("x", max=4)
    with pytest.raises(ConfigError, match="must be >= 6, got 5"):
        s.number("x", min=6)
    with pytest.raises(ConfigError, match="must be > 0, got -1"):
        sec("x: -1\n").number("x", positive=True)
    with pytest.raises(ConfigError, match=r"t\.yaml\.y: required key is missing"):
        s.number("y")
    assert s.number("y", default=2.0) == 2.0
    assert sec("x: null\n").optional_number("x") is None


def test_integer_boolean_string():
    s = sec("n: 3\nm: 3.0\nb: true\nmode: fast\n")
    assert s.integer("n", min=3) == 3
    with pytest.raises(ConfigError, match="expected an integer, got float 3.0"):
        s.integer("m")
    with pytest.raises(ConfigError, match="expected an integer, got bool True"):
        s.integer("b")
    with pytest.raises(ConfigError, match="must be >= 4, got 3"):
        s.integer("n", min=4)
    assert s.boolean("b") is True
    with pytest.raises(ConfigError, match="expected true or false, got 3"):
        s.boolean("n")
    assert s.string("mode", choices=("fast", "slow")) == "fast"
    with pytest.raises(ConfigError, match="'fast' is not one of: slow, medium"):
        s.string("mode", choices=("slow", "medium"))


def test_sections():
    s = sec("items:\n  - {a: 1}\n  - {a: 2}\nbad: [{a: 1}, 3]\nnone: null\n")
    items = s.sections("items")
    assert [i.number("a") for i in items] == [1.0, 2.0]
    assert items[1].where == "t.yaml.items[1]"
    with pytest.raises(ConfigError, match=r"t\.yaml\.bad\[1\]: expected a mapping, got int"):
        s.sections("bad")
    assert s.sections("none") == []
    assert s.section("absent", default=None).data == {}


# -- files ----------------------------------------------------------------------------

def test_invalid_yaml_gives_line_number():
    with pytest.raises(ConfigError, match=r"^bad\.yaml: invalid YAML at line 3: "):
        parse_yaml("a: 1\nb: [1, 2\nc: 3\n", "bad.yaml")
    with pytest.raises(ConfigError, match=r"^bad\.yaml: invalid YAML at line 2: "
                                          r"mapping values are not allowed here"):
        parse_yaml("a: 1\n  b: 2\n", "bad.yaml")


def test_top_level_must_be_mapping():
    with pytest.raises(ConfigError, match="expected a mapping, got list"):
        parse_yaml("- 1\n- 2\n", "list.yaml")
    with pytest.raises(ConfigError, match="expected a mapping, got null"):
        parse_yaml("", "empty.yaml")


def test_load_yaml_file(tmp_path):
    p = tmp_path / "scenario.yaml"
    p.write_text("rate_hz: 1e3\nfeed_mm_min: 94\n", encoding="utf-8")
    top, text = load_yaml(p)
    assert text == p.read_text(encoding="utf-8")
    assert top.where == "scenario.yaml"
    assert top.number("rate_hz") == 1000.0
    assert top.quantity("feed", "velocity") == pytest.approx(94e-3 / 60, rel=1e-15)
    top.finish()
    bad = tmp_path / "broken.yaml"
    bad.write_text("a: 1\nb: [\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"^broken\.yaml: invalid YAML at line \d+"):
        load_yaml(bad)
    with pytest.raises(ConfigError, match="cannot read machine model .*missing.yaml"):
        load_yaml(tmp_path / "missing.yaml", "machine model")


def test_config_error_is_value_error():
    assert issubclass(ConfigError, ValueError)


def test_yaml12_leading_dot_floats():
    s = sec("a: -.5\nb: +.5\nc: .5e3\n")
    assert s.data == {"a": -0.5, "b": 0.5, "c": 500.0}


def test_the_two_frequency_kinds_return_their_named_units():
    """`angular_frequency` is read in rad/s, `frequency_hz` in Hz, from either key suffix."""
    s = sec("a_hz: 2\nb_rad_s: 3\n")
    assert s.quantity("a", "angular_frequency") == pytest.approx(4 * math.pi, rel=1e-15)
    assert s.quantity("b", "frequency_hz") == pytest.approx(3 / (2 * math.pi), rel=1e-15)
    assert s.key_path("a_hz") == "t.yaml.a_hz"
    s.finish()


# -- hostile documents: refused at once, with the line --------------------------------

def test_nesting_deeper_than_the_limit_is_refused_fast():
    text = "a: 1\ndeep: " + "[" * 5000 + "]" * 5000 + "\n"
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"^d\.yaml:2: nested deeper than 64 levels"):
        parse_yaml(text, "d.yaml")
    assert time.monotonic() - t0 < 5.0
    def nested(lists: int) -> str:  # the top mapping, `lists` lists, the scalar: lists + 2
        return "a: " + "[" * lists + "1" + "]" * lists

    assert sec(nested(MAX_DEPTH - 2)).data["a"] is not None
    with pytest.raises(ConfigError, match="nested deeper than 64 levels"):
        sec(nested(MAX_DEPTH - 1))


def billion_laughs(levels: int = 9) -> str:
    lines = ["a0: &a0 [0.0, 0.0, 0.0]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, levels)]
    lines.append(f"points_mm: [{', '.join([f'*a{levels - 1}'] * 9)}]")
    return "\n".join(lines) + "\n"


def test_aliases_beyond_the_budget_are_refused_fast():
    text = billion_laughs()  # 10^9 nodes once expanded, from about 600 bytes
    assert len(text) < 700
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"^s\.yaml:5: aliases repeat more than 10000 nodes"):
        parse_yaml(text, "s.yaml")
    assert time.monotonic() - t0 < 1.0
    few = sec("a: &p [1, 2, 3]\nb: *p\nc: [*p, *p]\n")  # aliases within the budget still work
    assert few.data["c"] == [[1, 2, 3], [1, 2, 3]] and MAX_ALIAS_NODES == 10_000


def test_aliases_that_nest_beyond_the_depth_or_into_themselves_are_refused():
    chain = "a0: &a0 " + "[" * 40 + "1" + "]" * 40 + "\na1: &a1 " + "[" * 30 + "*a0" + "]" * 30
    with pytest.raises(ConfigError, match=r"^t\.yaml:2: alias \*a0 nests deeper than 64"):
        sec(chain)
    with pytest.raises(ConfigError, match=r"alias \*x inside the node it names"):
        sec("a: &x [1, *x]\n")
    with pytest.raises(ConfigError, match=r"alias \*x inside the node it names"):
        sec("a: &x {b: {c: *x}}\n")


@pytest.mark.parametrize(("text", "msg"), [
    ("a: " + "1" * 5000, r"^t\.yaml:1: cannot read the value '1111.*: Exceeds the limit \(4300 "
                         r"digits\) for integer string conversion: value has 5000 digits$"),
    ("a: !!timestamp 2001-13-45", r"^t\.yaml:1: cannot read the value '2001-13-45': month "
                                  r"must be in 1\.\.12$"),
    ("b: 2\na: !!float abc", r"^t\.yaml:2: cannot read the value 'abc': could not convert"),
])
def test_values_no_constructor_can_make_are_errors_at_their_line(text, msg):
    with pytest.raises(ConfigError, match=msg):
        sec(text)


def test_guarded_loader_keeps_yaml_11_rules_and_the_limits():
    assert yaml.load("a: 1e-8\nb: yes\n", Loader=GuardedLoader) == {"a": "1e-8", "b": True}
    with pytest.raises(YamlLimitError, match="nested deeper than 64 levels"):
        yaml.load("[" * 100 + "]" * 100, Loader=GuardedLoader)


def test_unknown_keys_of_different_types_are_named_without_sorting_errors():
    s = sec("rate_hz: 1\n1: 2\nfoo: 3\nnull: 4\n")
    s.number("rate_hz")
    with pytest.raises(ConfigError, match=r"^t\.yaml\.1: unknown key \(expected one of: "
                                          r"rate_hz\)$"):
        s.finish()


# -- the one check of numbers ---------------------------------------------------------

@pytest.mark.parametrize(("text", "msg"), [
    ("v: 1e-320", r"^t\.yaml\.v: 1e-320 is too small \(below 2\.23e-308, the smallest normal "
                  r"double\)$"),
    ("v: -1e-310", r"v: -1e-310 is too small"),
    ("v: " + "9" * 400, r"^t\.yaml\.v: must be finite, got 99999999999999999999\.\.\.\(400 "
                        r"characters\) \(beyond a double\)$"),
])
def test_numbers_that_are_no_normal_double_are_refused(text, msg):
    with pytest.raises(ConfigError, match=msg):
        sec(text).number("v")
    assert sec("v: 0\n").number("v") == 0.0  # zero is a number


def test_a_quantity_that_underflows_or_overflows_in_si_is_refused():
    with pytest.raises(ConfigError, match=r"^t\.yaml\.feed_um_s: 1e-305 is too small \(below "
                                          r"2\.23e-308, the smallest normal double, in SI "
                                          r"units\)$"):
        sec("feed_um_s: 1e-305\n").quantity("feed", "velocity", positive=True)
    with pytest.raises(ConfigError, match=r"^t\.yaml\.k_v_per_um: 1e\+305 is beyond a double "
                                          r"in SI units$"):
        sec("k_v_per_um: 1e305\n").quantity("k", "gain")
    with pytest.raises(ConfigError, match=r"start_um\[1\]: 1e-305 is too small"):
        sec("start_um: [0, 1e-305, 0]\n").quantities("start", "length")
    s = sec("a_mm: 2\n")
    assert s.quantity("a", "length", min=1e-3, max=2e-3) == 2e-3
    with pytest.raises(ConfigError, match=r"a_mm: must be <= 0\.001 in SI units, got 2$"):
        s.quantity("a", "length", max=1e-3)
    assert check_number("x", 3, factor=1e-3) == 3e-3


def test_integers_stay_within_the_64_bit_range_of_ros_parameters():
    big = 2**63
    with pytest.raises(ConfigError, match=r"^t\.yaml\.seed: must be within the 64-bit integer "
                                          r"range \(-9223372036854775808\.\.9223372036854775807"
                                          r"\), got 9223372036854775808$"):
        sec(f"seed: {big}\n").integer("seed", min=0)
    assert sec(f"seed: {big - 1}\n").integer("seed", min=0) == big - 1
    with pytest.raises(ConfigError, match=r"must be <= 9, got 10"):
        sec("n: 10\n").integer("n", max=9)
