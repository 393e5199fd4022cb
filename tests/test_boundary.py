"""The input boundary (rotri_exec.boundary): every malformed input is an InvalidInput naming the field.

Hostile cases one by one, then hypothesis: mutated proposal dicts and raw bytes, through the
whole boundary, may raise InvalidInput and nothing else.
"""

import copy
import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rotri_exec import boundary, formats
from rotri_exec.exceptions import BodyTooLarge, InvalidInput, ObjectNotFound, ValidationErrors

ROOT = Path(__file__).resolve().parents[1]
TEXT = (ROOT / "examples" / "proposal_tray_lift.json").read_text()
EXAMPLE = json.loads(TEXT)


def _with(fn):
    d = copy.deepcopy(EXAMPLE)
    fn(d)
    return d


def _field(exc_info) -> str:
    return exc_info.value.field


def test_the_example_passes():
    p = formats.parse_proposal(boundary.decode_json(TEXT.encode()))
    assert p.T == len(EXAMPLE["dense"]["left"]["pose"])


@pytest.mark.parametrize("raw,field,words", [
    ("[" * 100_000, "body", "nested 100000 deep"),
    ('{"a": ' * 40 + "1" + "}" * 40, "body", "nested 40 deep"),
    (b'{"format": "rotri-proposal/1", "robot": "\xff"}', "body", "UTF-8"),
    ('{"dt": ' + "7" * 5000 + "}", "dt", "5000 digits"),
    ('{"state": {"q": [1, -' + "7" * 5000 + "]}}", "state.q[1]", "5000 digits"),
    ('{"dt": 1e400}', "dt", "range of a double"),
    ('{"dense": {"left": {"pose": [[0, -1e999]]}}}', "dense.left.pose[0][1]", "range of a double"),
    ('{"dt": NaN}', "dt", "NaN"),
    ('{"dt": -Infinity}', "dt", "Infinity"),
    ('{"format": ', "body", "malformed"),
    ("", "body", "empty"),
])
def test_hostile_json_names_the_field(raw, field, words):
    with pytest.raises(InvalidInput) as info:
        boundary.decode_json(raw.encode() if isinstance(raw, str) else raw)
    assert _field(info) == field and words in str(info.value)


def test_string_brackets_do_not_count_as_depth():
    assert boundary.decode_json('{"name": "' + "[" * 1000 + '"}') == {"name": "[" * 1000}


@pytest.mark.parametrize("mutate,field,words", [
    (lambda d: d.update(dt="0.5"), "dt", "a string"),
    (lambda d: d.update(dt=True), "dt", "a boolean"),
    (lambda d: d["state"]["q"].__setitem__(3, "0.1"), "state.q[3]", "a string"),
    (lambda d: d["dense"]["left"]["gripper"].__setitem__(2, True), "dense.left.gripper[2]", "a boolean"),
    (lambda d: d["dense"]["right"]["pose"][4].__setitem__(0, "0.3"), "dense.right.pose[4][0]", "a string"),
    (lambda d: d["keyposes"]["index"].__setitem__(0, False), "keyposes.index[0]", "a boolean"),
    (lambda d: d.update(dt=1e300), "dt", "less than or equal to 10"),
    (lambda d: d.update(dt=1e-9), "dt", "greater than or equal to 0.001"),
    (lambda d: d.update(dt=0), "dt", "greater than or equal to 0.001"),
    (lambda d: d["dense"]["left"]["pose"][2].__setitem__(2, 1e300), "dense.left.pose[2][2]", "less than"),
    (lambda d: d["scene"]["objects"][0]["pose"].__setitem__(0, -50.0), "scene.objects[0].pose[0]", "greater"),
    (lambda d: d["scene"]["objects"][0]["shape"]["size"].__setitem__(1, 1e9), "scene.objects[0].shape.size[1]",
     "less than"),
    (lambda d: d["state"]["q"].__setitem__(0, 1e300), "state.q[0]", "less than"),
    (lambda d: d.update(object=7), "object", "string"),
])
def test_strict_types_and_ranges_name_the_field(mutate, field, words):
    with pytest.raises(ValidationErrors) as info:
        formats.parse_proposal(_with(mutate))
    assert _field(info) == field and words in str(info.value), str(info.value)
    assert info.value.errors[0]["field"] == field


def test_several_errors_are_all_listed():
    d = _with(lambda d: d.update(dt="x") or d["state"]["q"].__setitem__(0, "y"))
    with pytest.raises(ValidationErrors) as info:
        formats.parse_proposal(d)
    assert {e["field"] for e in info.value.errors} == {"dt", "state.q[0]"}
    assert "and 1 more" in str(info.value)


def test_not_an_object_says_what_the_body_must_be():
    with pytest.raises(InvalidInput) as info:
        boundary.check_proposal_dict([1, 2])
    assert "JSON object" in str(info.value) and "Content-Type: application/json" in str(info.value)


def test_step_limit_is_the_executor_configs():
    from rotri_exec.config import ExecutorConfig

    n = ExecutorConfig().max_steps + 1
    d = _with(lambda d: [d["dense"][a].update(pose=[d["dense"][a]["pose"][0]] * n, gripper=[1.0] * n)
                         for a in ("left", "right")])
    with pytest.raises(InvalidInput, match="ExecutorConfig.max_steps") as info:
        formats.parse_proposal(d)
    assert _field(info) == "dense.left.pose"
    with pytest.raises(InvalidInput, match="exceed the limit of 10 "):
        formats.parse_proposal(EXAMPLE, max_steps=10)


@pytest.mark.parametrize("mutate,field", [
    (lambda d: d.update(object="cup"), "object"),
    (lambda d: d["scene"]["held"].update(left="cup"), "scene.held.left"),
    (lambda d: d["scene"]["held"].update(right="mug"), "scene.held.right"),
    (lambda d: d["scene"].update(attached={"lid": "tray"}), "scene.attached.lid"),
])
def test_unknown_object_names_name_the_field(mutate, field):
    with pytest.raises(ObjectNotFound) as info:
        formats.parse_proposal(_with(mutate))
    assert info.value.field == field and str(info.value).startswith(field + ": unknown object")


def test_files_too_large_and_unreadable(tmp_path):
    f = tmp_path / "p.json"
    f.write_text(TEXT)
    with pytest.raises(BodyTooLarge):
        boundary.read_bytes(f, limit=100)
    with pytest.raises(InvalidInput, match="cannot read"):
        boundary.read_bytes(tmp_path / "missing.json")
    assert formats.read_proposal(f).T == len(EXAMPLE["dense"]["left"]["pose"])


def test_output_paths_are_checked_before_work(tmp_path):
    with pytest.raises(InvalidInput, match="does not exist") as info:
        boundary.output_path("/missing/dir/p.json", "--out")
    assert _field(info) == "--out"
    with pytest.raises(InvalidInput, match="is a directory"):
        boundary.output_path(tmp_path)
    assert boundary.output_path(tmp_path / "p.json") == tmp_path / "p.json"
    assert boundary.output_path(None) is None


def test_field_names_and_locations_round_trip():
    for loc in (["dense", "left", "pose", 3, 2], ["state", "q", 1], ["body"], ["scene", "held", "left"]):
        assert boundary.loc_of(boundary.field_name(loc)) == loc


# ---- fuzz: only InvalidInput may escape ---------------------------------------------

json_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.integers(min_value=10**300, max_value=10**320)
    | st.text(max_size=6),
    lambda ch: st.lists(ch, max_size=4) | st.dictionaries(st.text(max_size=6), ch, max_size=4), max_leaves=12)

PATHS = [("format",), ("robot",), ("state",), ("state", "q"), ("state", "q", 0), ("state", "gripper"),
         ("state", "gripper", "left"), ("dense",), ("dense", "left"), ("dense", "left", "pose"),
         ("dense", "left", "pose", 0), ("dense", "left", "pose", 0, 3), ("dense", "right", "gripper"),
         ("dense", "right", "gripper", 1), ("dt",), ("keyposes",), ("keyposes", "index"), ("keyposes", "left"),
         ("scene",), ("scene", "objects"), ("scene", "objects", 0, "shape"), ("scene", "objects", 0, "pose"),
         ("scene", "held"), ("scene", "held", "left"), ("scene", "attached"), ("object",), ("rotri",),
         ("rotri", 0), ("pointflow",)]


def _set(d, path, value):
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
@given(edits=st.lists(st.tuples(st.sampled_from(PATHS), json_values), min_size=1, max_size=3))
def test_fuzz_mutated_proposals(edits):
    d = copy.deepcopy(EXAMPLE)
    for path, value in edits:
        try:
            _set(d, path, value)
        except (KeyError, IndexError, TypeError):
            pass  # an earlier edit replaced a parent: this one does not apply
    try:
        formats.parse_proposal(json.loads(json.dumps(d)))
    except InvalidInput:
        pass
    except ObjectNotFound as exc:  # an unknown name: must name its field
        assert exc.field


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
@given(raw=st.one_of(
    st.binary(max_size=200),
    st.text(alphabet='{}[]",:0123456789.eE-+ tfnrulasNIy\\', max_size=200).map(str.encode),
    st.builds(lambda cut, junk: TEXT.encode()[:cut] + junk, st.integers(0, len(TEXT)), st.binary(max_size=20)),
    st.builds(lambda n, c: (c * n).encode(), st.integers(0, 5000), st.sampled_from(["[", "{", '{"a":', "-", "9"])),
))
def test_fuzz_raw_bytes(raw):
    try:
        data = boundary.decode_json(raw)
        formats.parse_proposal(data)
    except InvalidInput:
        pass
    except ObjectNotFound as exc:
        assert exc.field
