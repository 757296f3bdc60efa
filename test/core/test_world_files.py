"""Bad world files are refused with one line that names the key; good ones load as written.

Issue 13's fifteen bad files, each as a case, and a property test that mutates the default file
(``config/world.yaml``) in every section, the wall and camera lists included: a value of the
wrong type, length or finiteness, a key missing or extra, a list entry added or dropped. Every
result either loads, holding the value it was given, or fails with a :class:`ConfigError` of
one line naming the key by its path (``cameras[1].direction``). An oracle that knows the file's
types says which of the two it must be: a mutation of the wrong type must fail.

A handful of those files given to a real executable (``world_sim``) are in
``test/integration/test_world_file_errors.py``.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from planar_batting_ros.core.config import (
    CAMERA_NAME,
    OLD_CAMERA_FORM,
    WorldConfig,
    load_world_config,
    world_config_from_dict,
    world_config_to_dict,
)
from planar_batting_ros.errors import ConfigError

WORLD_FILE = Path(__file__).resolve().parents[2] / "config" / "world.yaml"
DEFAULT_FILE = yaml.safe_load(WORLD_FILE.read_text())

SAFE_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
SAFE_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)

# Issue 13's bad files, tried as a new user would; the first six are the ones that ended in a
# traceback or were accepted. Each: (file text, the key its error must name).
ISSUE_FILES = [
    ("walls: 3\n", "walls"),
    ("bat: {length: \"x\"}\n", "bat.length"),
    ("goal: {deltas: [0.1, \"a\"]}\n", "goal.deltas[1]"),
    ("serve: {x_range: [1]}\n", "serve.x_range"),
    ("gravity: [0, \"down\"]\n", "gravity"),
    ("friction: .inf\n", "friction"),
    ("restitution: 1.5\n", "restitution"),
    ("bat: {length: -1}\n", "bat.length"),
    ("goal: {deltas: []}\n", "goal.deltas"),
    ("serve: {x_range: [7.0, 1.0]}\n", "serve.x_range"),
    ("gravityy: [0.0, -1.0]\n", "gravityy"),
    ("camera: {rate: 0.0}\n", "cameras:"),  # the old form: the line says what to write
    ("cameras: [{name: side, center: [-8, 2.5], direction: [0, 0]}]\n", "cameras[0].direction"),
    ("cameras: [{name: side, center: [-8, 2.5], direction: [1, 0], rate: .nan}]\n",
     "cameras[0].rate"),
    ("bat: {length: yes}\n", "bat.length"),
]


def assert_one_line_naming(error: ConfigError, key: str) -> None:
    message = str(error)
    assert message and "\n" not in message and "\r" not in message, repr(message)
    assert key in message, f"{key!r} not named in {message!r}"


@pytest.mark.parametrize("text, key", ISSUE_FILES, ids=[text.strip() for text, _ in ISSUE_FILES])
def test_issue_13s_bad_files_are_one_line_naming_the_key(tmp_path, text, key):
    path = tmp_path / "world.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as caught:
        load_world_config(path)
    assert_one_line_naming(caught.value, key)


@pytest.mark.parametrize("text, key", [
    ("[1, 2]\n", "the world file"),
    ("0\n", "the world file"),
    ("bat: ~\n", "bat"),
    ("bat: [unclosed\n", "flow sequence (line 1, column 6)"),
    ("bat: {length: 2}\nbat: {length: 3}\n", "'bat' is given twice"),
    ("impulse_noise_stddev: 1e-4\n", "impulse_noise_stddev"),
    ("walls: [{name: left, start: [0, 0]}]\n", "walls[0].end is missing"),
    ("walls: [{name: left, start: [0, 0], end: [0, 0]}]\n", "walls[0].start and walls[0].end"),
    ("cameras: [{name: side, center: [0, 0], direction: [1, 0]},"
     " {name: side, center: [0, 0], direction: [0, 1]}]\n", "cameras[0].name and cameras[1].name"),
    ("cameras: [{name: 'side view', center: [0, 0], direction: [1, 0]}]\n", "cameras[0].name"),
    ("cameras: [{name: 2, center: [0, 0], direction: [1, 0]}]\n", "cameras[0].name"),
    ("cameras: [{name: side, center: [0, 0], direction: [1, 0], focus: 1.0}]\n",
     "cameras[0].focus"),
    ("drain_height: " + "9" * 400 + "\n", "drain_height"),
    ("goal: {center: [7, 3, 0]}\n", "goal.center"),
    ("serve: {speed_range: [0.5]}\n", "serve.speed_range"),
    ("serve: {x_range: [9.0, 10.0]}\n", "serve.x_range must be within the walls"),
    ("? [a, b]\n: 1\n", "unhashable key"),
    ("? !!set {a}\n: 1\n", "unhashable key"),
    ("gravity: &itself [*itself, 1]\n", "gravity must be a pair"),
    ("gravity: " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
    ("goal: {deltas: [[0.1], 0.2]}\n", "goal.deltas[0]"),
    ("\xff\n", "not UTF-8"),
    ("drain_height: 4.0\n", "serve.y_range must be above drain_height"),
])
def test_more_bad_files_are_one_line_naming_the_key(tmp_path, text, key):
    path = tmp_path / "world.yaml"
    path.write_bytes(text.encode("latin-1"))  # "\xff": a byte that is not UTF-8
    with pytest.raises(ConfigError) as caught:
        load_world_config(path)
    assert_one_line_naming(caught.value, key)


def test_yaml_merge_keys_work_and_their_keys_may_be_overridden(tmp_path):
    path = tmp_path / "world.yaml"
    path.write_text("bat: {<<: {length: 3, angle_min: -0.4}, length: 4}\n")
    bat = load_world_config(path).bat
    assert (bat.length, bat.angle_min) == (4.0, -0.4)


@settings(max_examples=300, deadline=None)
@given(edits=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 3),
                                st.sampled_from(list("[]{}:,-#&*!|>'\"%@?<~ \t\n.x0"))),
                      min_size=1, max_size=4))
def test_a_garbled_world_file_loads_or_is_one_line(tmp_path_factory, edits):
    """Characters inserted into and cut from the default file's text: whatever YAML makes of
    it, the result loads or is one line of ConfigError, never another exception."""
    text = WORLD_FILE.read_text()
    for where, cut, character in edits:
        at = int(where * len(text))
        text = text[:at] + character + text[at + cut:]
    path = tmp_path_factory.mktemp("garbled") / "world.yaml"
    path.write_text(text)
    try:
        load_world_config(path)
    except ConfigError as error:
        assert str(error) and "\n" not in str(error), repr(str(error))


def test_a_number_typed_without_a_dot_says_how_to_write_it():
    with pytest.raises(ConfigError, match=r"write the number with a dot, e\.g\. 1\.0e-4"):
        world_config_from_dict(yaml.safe_load("impulse_noise_stddev: 1e-4"))


def test_the_old_camera_form_is_its_own_line():
    with pytest.raises(ConfigError) as caught:
        world_config_from_dict({"camera": {"noise_stddev": 0.1}})
    assert str(caught.value) == OLD_CAMERA_FORM


# -- the property test ---------------------------------------------------------------------------
# A path is a tuple of keys and indices into the file's tree, ("cameras", 1, "direction").

VARIABLE_LISTS = {("goal", "deltas")}  # lists of numbers of any length; the others are pairs
LIST_ENTRY_KINDS = {"walls": "wall", "cameras": "camera"}
# The rule, written again here rather than read from the code under test: a camera's name is a
# token of its topic camera/<name>/segment, a letter first.
TOPIC_TOKEN = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
REQUIRED_KEYS = {"wall": {"name", "start", "end"}, "camera": {"name", "center", "direction"}}


def key_path(path: tuple) -> str:
    """("cameras", 1, "direction") -> "cameras[1].direction" (as the errors write it)."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


def kind_of(path: tuple, value) -> str:
    """What the default file holds at ``path``: a mapping, a list of entries, a pair, a list
    of numbers, a number or a name."""
    if isinstance(value, dict):
        return "mapping"
    if isinstance(value, list):
        if value and isinstance(value[0], dict):
            return "entries"
        return "numbers" if path in VARIABLE_LISTS else "pair"
    return "name" if isinstance(value, str) else "number"


def all_paths(tree, path=()):
    """(path, value) of every node of the tree but its root."""
    items = tree.items() if isinstance(tree, dict) else enumerate(tree)
    for key, value in items:
        yield path + (key,), value
        if isinstance(value, (dict, list)):
            yield from all_paths(value, path + (key,))


PATHS = dict(all_paths(DEFAULT_FILE))
KINDS = {path: kind_of(path, value) for path, value in PATHS.items()}
MAPPINGS = [()] + [path for path, kind in KINDS.items() if kind == "mapping"]
LISTS = [path for path, kind in KINDS.items() if kind in ("entries", "numbers", "pair")]


def entry_kind(path: tuple) -> str | None:
    """"camera" for a path inside one camera's entry (cameras[i]...), "wall" for a wall's."""
    if len(path) >= 2 and path[0] in LIST_ENTRY_KINDS and isinstance(path[1], int):
        return LIST_ENTRY_KINDS[path[0]]
    return None


def fits(path: tuple, value) -> bool | None:
    """Whether ``value`` has the type, length and finiteness the file wants at ``path``
    (a value that fits may still be out of range); ``None``: cannot tell (a mapping)."""
    kind = KINDS[path]
    if kind == "number":
        return _is_number(value)
    if kind == "pair":
        return isinstance(value, list) and len(value) == 2 and all(map(_is_number, value))
    if kind == "numbers":
        return isinstance(value, list) and len(value) > 0 and all(map(_is_number, value))
    if kind == "name":
        if entry_kind(path) == "camera":
            return isinstance(value, str) and TOPIC_TOKEN.fullmatch(value) is not None
        return isinstance(value, str) and value != ""
    if kind == "entries":
        return False if not isinstance(value, list) or not value else None
    return False if not isinstance(value, dict) else None


def _is_number(value) -> bool:
    """A finite real: floats up to the largest (1.8e308) are, as are ints within a float's
    range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int beyond a float's range
        return False


def get(tree, path: tuple):
    for part in path:
        tree = tree[part]
    return tree


SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-2**1100, 2**1100),  # and beyond a float's range
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, "x", "", "1e-4", "side view", 0, -1.0]),
    st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=6))
ANY_VALUE = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4),
    st.dictionaries(st.text(max_size=5), inner, max_size=2)), max_leaves=6)
NUMBERS = st.one_of(st.integers(-10, 10), st.floats(-20.0, 20.0))


def values_of_the_right_type(kind: str):
    """Values that have the type and length the file wants (their range is anyone's): they
    must load as written or fail naming the key's range."""
    return {"number": NUMBERS, "pair": st.lists(NUMBERS, min_size=2, max_size=2),
            "numbers": st.lists(NUMBERS, min_size=1, max_size=4),
            "name": st.from_regex(TOPIC_TOKEN, fullmatch=True)}.get(kind, st.just({}))


BAD_NUMBERS = st.sampled_from([True, False, math.nan, math.inf, -math.inf, "1e-4", "2", None])


def near_misses(kind: str):
    """Values a user might write that are of the wrong type, length or finiteness."""
    pair_with_a_bad_number = st.tuples(NUMBERS, BAD_NUMBERS).flatmap(
        lambda pair: st.permutations(list(pair)))
    return {"number": st.one_of(BAD_NUMBERS, st.lists(NUMBERS, min_size=1, max_size=2)),
            "pair": st.one_of(st.lists(NUMBERS, max_size=1),
                              st.lists(NUMBERS, min_size=3, max_size=4),
                              pair_with_a_bad_number, NUMBERS),
            "numbers": st.one_of(st.just([]), NUMBERS, st.lists(
                st.one_of(NUMBERS, BAD_NUMBERS), min_size=1, max_size=4)),
            "name": st.sampled_from(["", "2nd", "_side", "side view", "side-view", "side/a",
                                     "síde", True, 3, None])}.get(kind, ANY_VALUE)


EXTRA_KEYS = st.from_regex(r"[a-z][a-z_]{0,9}", fullmatch=True)


@st.composite
def mutations(draw):
    """A mutated copy of the default file and what the result must be: ``(tree, how, path,
    value, expected)``; ``how`` one of replace, delete, extra (a key added) and append (a list
    entry added), ``path`` the key changed, ``expected`` "fail", "load" or "either"."""
    tree = copy.deepcopy(DEFAULT_FILE)
    how = draw(st.sampled_from(["replace"] * 3 + ["delete", "extra", "append"]))
    if how == "replace":
        # A kind first, then a key of that kind: the file has few names and pairs among many
        # numbers, and the names are where the camera's topic rule is checked.
        kind = draw(st.sampled_from(sorted(set(KINDS.values()))))
        path = draw(st.sampled_from(sorted((p for p in PATHS if KINDS[p] == kind), key=str)))
        value = draw(st.one_of(ANY_VALUE, values_of_the_right_type(kind), near_misses(kind)))
        get(tree, path[:-1])[path[-1]] = value
        verdict = fits(path, value)
        return tree, how, path, value, "fail" if verdict is False else "either"
    if how == "delete":
        path = draw(st.sampled_from(sorted(PATHS, key=str)))
        del get(tree, path[:-1])[path[-1]]
        return tree, how, path, None, _after_deleting(path)
    if how == "extra":
        parent = draw(st.sampled_from(MAPPINGS))
        mapping = get(tree, parent)
        key = draw(EXTRA_KEYS.filter(lambda k: k not in mapping))
        mapping[key] = draw(ANY_VALUE)
        return tree, how, parent + (key,), None, "fail"
    parent = draw(st.sampled_from(LISTS))
    items = get(tree, parent)
    if KINDS[parent] == "entries" and draw(st.booleans()):
        value = copy.deepcopy(draw(st.sampled_from(items)))  # a second entry of the same name
        items.append(value)
        return tree, how, parent + (len(items) - 1,), value, "fail"
    value = draw(ANY_VALUE)
    items.append(value)
    if KINDS[parent] == "numbers":
        expected = "either" if _is_number(value) else "fail"
    elif KINDS[parent] == "pair":
        expected = "fail"  # three numbers are not a pair
    else:
        expected = "fail" if not isinstance(value, dict) else "either"
    return tree, how, parent + (len(items) - 1,), value, expected


def _after_deleting(path: tuple) -> str:
    kind = entry_kind(path)
    if kind is not None and len(path) == 3:
        return "fail" if path[2] in REQUIRED_KEYS[kind] else "load"
    parent = path[:-1]
    if parent and KINDS[parent] == "pair":
        return "fail"
    return "load"  # a key of a section or of the file takes its default; lists stay non-empty


def culprits(how: str, path: tuple) -> list[str]:
    """The keys an error may name for this mutation: the one mutated (or added or missing),
    and for a change inside a pair or a list's length, the pair or the list."""
    names = [key_path(path)]
    if path[0] in ("walls", "drain_height"):
        names.append(path[0])  # they bound the serve: "serve.x_range must be within the walls"
    parent = path[:-1]
    if parent and (KINDS.get(parent) in ("pair", "entries") or how in ("delete", "append")):
        names.append(key_path(parent))
    return names


def appended_number(path: tuple, value):
    """The mutation that appends ``value`` to the list of numbers at ``path``, as
    :func:`mutations` gives it."""
    tree = copy.deepcopy(DEFAULT_FILE)
    items = get(tree, path)
    items.append(value)
    return tree, "append", path + (len(items) - 1,), value, (
        "either" if _is_number(value) else "fail")


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutations())
@example(appended_number(("goal", "deltas"), 1e308))  # a float below the largest is a number
@example(appended_number(("goal", "deltas"), 2**1100))  # an int past a float's range is not
def test_a_mutated_world_file_loads_as_written_or_fails_naming_the_key(mutation):
    tree, how, path, value, expected = mutation
    # Through YAML text, as a user's file would come (NaN written as .nan, and so on); with
    # libyaml where it is installed, five times faster than PyYAML's own reader.
    data = yaml.load(yaml.dump(tree, Dumper=SAFE_DUMPER), Loader=SAFE_LOADER)
    event(f"{how}, expected {expected}")  # --hypothesis-show-statistics: the mix of cases
    try:
        world = world_config_from_dict(data)
    except ConfigError as error:
        event("refused")
        assert expected != "load", f"{how} {key_path(path)}: refused a valid file: {error}"
        message = str(error)
        assert message and "\n" not in message and "\r" not in message, repr(message)
        assert any(name in message for name in culprits(how, path)), (
            f"{how} {key_path(path)}: the error does not name the key: {message!r}")
        return
    assert expected != "fail", f"{how} {key_path(path)} = {value!r}: accepted"
    event("loaded")
    if how == "replace" and KINDS[path] in ("number", "pair", "numbers", "name"):
        # What loaded is what was written (a value ignored, or read from a default, fails here).
        assert get(world_config_to_dict(world), path) == value


def test_the_mutations_reach_every_section_and_entry():
    """The property test's paths cover the whole file: every section, every camera and wall."""
    tops = {path[0] for path in PATHS}
    assert tops == set(DEFAULT_FILE) == {f for f in world_config_to_dict(WorldConfig())}
    for key in ("cameras", "walls"):
        for i in range(len(DEFAULT_FILE[key])):
            assert {path[2] for path in PATHS if len(path) == 3 and path[:2] == (key, i)} == set(
                DEFAULT_FILE[key][i])


@settings(deadline=None)  # the first call imports rclpy
@given(st.from_regex(CAMERA_NAME, fullmatch=True))
def test_every_allowed_camera_name_makes_a_valid_topic_name(name):
    from rclpy.validate_full_topic_name import validate_full_topic_name

    validate_full_topic_name(f"/camera/{name}/segment")  # raises InvalidTopicNameException if not


def test_names_the_ros_rules_refuse_are_refused(tmp_path):
    for bad in ("2nd", "_side", "side-view", "side/view", "", "síde"):
        entry = {"name": bad, "center": [0, 0], "direction": [1, 0]}
        with pytest.raises(ConfigError, match=re.escape("cameras[0].name")):
            world_config_from_dict({"cameras": [entry]})
