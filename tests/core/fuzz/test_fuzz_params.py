"""Fuzzed parameter files: random YAML trees, mutated valid sets, arbitrary bytes.

``torsion.params.load`` returns a DriveParams or raises ParameterError with one line; a value made wrong
at a leaf of a valid set gives an error naming that leaf (``inertias[1]``, ``couplers[0].stiffness``,
``motor.resistance``). Through the command line (``torsion model --params FILE``) the same files give a
result or exit 2 with one line on stderr: never a traceback.
"""
from __future__ import annotations

import copy
import math

import pytest
import yaml
from fuzzing import examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from torsion import params
from torsion.cli import main as cli
from torsion.errors import ParameterError

KEYS = sorted(params._TOP_KEYS | params._COUPLER_KEYS | params._MOTOR_KEYS) + ["", "x", "units "]
SCALARS = (st.none() | st.booleans() | st.integers(-10**400, 10**400) | st.integers(-5, 5)
           | st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(["SI", "oz-in", "1e-3", "abc", "nan"])
           | st.text(max_size=8))
TREES = st.recursive(SCALARS, lambda kids: st.lists(kids, max_size=4)
                     | st.dictionaries(st.sampled_from(KEYS) | st.integers(-2, 2) | st.none() | st.booleans(),
                                       kids, max_size=5), max_leaves=20)
VALID = params.to_mapping(params.load("lofaro2008"))
BAD_NUMBERS = (st.none() | st.booleans() | st.text(max_size=5).filter(lambda s: not _is_float(s))
               | st.sampled_from([math.nan, math.inf, -math.inf, 10**400, "inf", [], {}, [1.0]]))


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _leaves(tree, path=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, f"{path}.{k}" if path else k)
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path


NUMERIC_LEAVES = [p for p in _leaves(VALID) if p not in ("name", "units")]


def _set(tree, path: str, value):
    import re
    parts = re.findall(r"[A-Za-z_]+|\[\d+\]", path)
    node = tree
    for p in parts[:-1]:
        node = node[int(p[1:-1])] if p.startswith("[") else node[p]
    last = parts[-1]
    if last.startswith("["):
        node[int(last[1:-1])] = value
    else:
        node[last] = value


def _load_file(tmp_path_factory, text: str | bytes):
    f = tmp_path_factory.mktemp("p") / "set.yaml"
    f.write_bytes(text if isinstance(text, bytes) else text.encode())
    try:
        return params.load(f), ""
    except ParameterError as err:
        msg = str(err)
        assert "\n" not in msg, f"error of more than one line: {msg!r}"
        return None, msg


@settings(max_examples=examples(300))
@given(tree=TREES)
def test_random_yaml_tree_loads_or_one_line_error(tmp_path_factory, tree):
    _load_file(tmp_path_factory, yaml.safe_dump(tree))


@settings(max_examples=examples(150))
@given(tree=st.dictionaries(st.sampled_from(sorted(params._TOP_KEYS)), TREES, max_size=8))
def test_random_top_level_mapping_loads_or_one_line_error(tmp_path_factory, tree):
    _load_file(tmp_path_factory, yaml.safe_dump({**copy.deepcopy(VALID), **tree}))


@settings(max_examples=examples(200))
@given(leaf=st.sampled_from(NUMERIC_LEAVES), value=BAD_NUMBERS)
def test_bad_value_at_a_leaf_is_named(tmp_path_factory, leaf, value):
    tree = copy.deepcopy(VALID)
    _set(tree, leaf, value)
    p, msg = _load_file(tmp_path_factory, yaml.safe_dump(tree))
    if p is None:
        assert f"'{leaf}'" in msg or f"'{leaf.split('.')[0]}'" in msg, f"{leaf}={value!r}: {msg}"
    else:  # None for an optional key is its default
        assert value is None and leaf in ("motor.supply_voltage", "motor.drive_pole_rad_s", "delay_s")


YAMLISH = st.lists(st.sampled_from(["a:", " ", "\n", "-", "[", "]", "{", "}", ":", "'", '"', "!!", "&x", "*x", "#",
                                    "2001-02-30", "1e400", "units: SI", "inertias:", "\t", "%YAML 1.1\n", "?"]),
                   max_size=30).map("".join)


@settings(max_examples=examples(200))
@given(data=st.binary(max_size=200) | st.text(max_size=200).map(str.encode) | YAMLISH.map(str.encode))
def test_arbitrary_bytes_load_or_one_line_error(tmp_path_factory, data):
    _load_file(tmp_path_factory, data)


@settings(max_examples=examples(60), suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(tree=TREES | st.dictionaries(st.sampled_from(sorted(params._TOP_KEYS)), TREES, max_size=8)
       .map(lambda t: {**copy.deepcopy(VALID), **t}))
def test_cli_never_tracebacks(tmp_path_factory, capsys, tree):
    f = tmp_path_factory.mktemp("p") / "set.yaml"
    f.write_text(yaml.safe_dump(tree))
    capsys.readouterr()
    rc = cli(["model", "--params", str(f)])
    err = capsys.readouterr().err
    assert rc in (0, 2)
    if rc == 2:
        assert err.count("\n") == 1 and err.startswith("torsion model: error: "), err


@pytest.mark.parametrize("value", [5e-324, 1e-310])
def test_subnormal_inertia_is_taken_or_refused_in_one_line(tmp_path_factory, capsys, value):
    tree = copy.deepcopy(VALID)
    tree["inertias"][1] = value
    f = tmp_path_factory.mktemp("p") / "set.yaml"
    f.write_text(yaml.safe_dump(tree))
    rc = cli(["model", "--params", str(f)])
    err = capsys.readouterr().err
    assert rc == 0 or (rc == 2 and err.count("\n") == 1), err


@pytest.mark.parametrize("text", ["units: SI\ninertias: 2001-02-30\n", "[" * 2000 + "]" * 2000, "@", "a: [1\n"])
def test_yaml_the_parser_refuses_is_one_line(tmp_path_factory, text):
    """An impossible date (a ValueError inside PyYAML), deep nesting, a bad token, an open bracket."""
    p, msg = _load_file(tmp_path_factory, text)
    assert p is None and "not valid YAML" in msg
