"""Wire formats: proposal round trip, schemas in sync with the models, PerAct2 layout."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from rotri_exec.exceptions import FormatVersionError, InvalidInput, ObjectNotFound, QuaternionError
from rotri_exec.formats import (
    SCHEMA_DIR,
    from_peract2,
    load_file,
    loads,
    proposal_from_dict,
    proposal_to_arrays,
    proposal_to_dict,
    to_peract2,
)

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "proposal_tray_lift.json"


@pytest.fixture(scope="module")
def example():
    return load_file(EXAMPLE)


def test_example_proposal_round_trip(example):
    p = proposal_from_dict(example)
    assert p.T == len(example["dense"]["left"]["pose"])
    d = proposal_to_dict(p)
    p2 = proposal_from_dict(json.loads(json.dumps(d)))
    np.testing.assert_array_equal(p2.targets(), p.targets())
    np.testing.assert_array_equal(p2.rotri, p.rotri)
    np.testing.assert_array_equal(p2.keyposes.index, p.keyposes.index)
    assert p2.scene.names == ("tray",) and p2.object == "tray"


def test_schemas_are_generated_from_the_models():
    pytest.importorskip("pydantic")
    from rotri_exec.service.models import SCHEMAS, schema_text

    for name in SCHEMAS:
        path = SCHEMA_DIR / f"rotri-{name}-1.schema.json"
        assert path.read_text() == schema_text(name), f"{path.name} is stale: python -m rotri_exec.service.models"


def test_example_validates_against_the_schema(example):
    pytest.importorskip("pydantic")
    from rotri_exec.service.models import Proposal

    Proposal.model_validate(example)
    bad = copy.deepcopy(example)
    bad["dense"]["left"]["pose"][0] = bad["dense"]["left"]["pose"][0][:6]
    with pytest.raises(Exception, match="dense.left.pose.0"):
        Proposal.model_validate(bad)


@pytest.mark.parametrize("mutate,exc,field", [
    (lambda d: d.update(format="rotri-proposal/2"), FormatVersionError, "format"),
    (lambda d: d.pop("state"), InvalidInput, "state"),
    (lambda d: d["state"].pop("q"), InvalidInput, "state.q"),
    (lambda d: d["dense"]["right"].update(gripper=[0.5] * 3), InvalidInput, "dense.right.gripper"),
    (lambda d: d["dense"]["left"]["pose"][2].__setitem__(3, 0.0) or
     [d["dense"]["left"]["pose"][2].__setitem__(i, 0.0) for i in range(3, 7)], QuaternionError, "dense.left.pose"),
    (lambda d: d["dense"]["left"]["gripper"].__setitem__(0, 1.2), InvalidInput, "dense.left.gripper[0]"),
    (lambda d: d.update(object="cup"), ObjectNotFound, "cup"),
    (lambda d: d["keyposes"].update(index=[0, 1, 2, 999]), InvalidInput, "keyposes.index"),
    (lambda d: d.update(robot="ur5"), InvalidInput, "robot"),
])
def test_bad_proposals_name_the_field(example, mutate, exc, field):
    d = copy.deepcopy(example)
    mutate(d)
    with pytest.raises(exc) as info:
        proposal_from_dict(d)
    assert field in str(info.value)


def test_nan_literals_are_rejected():
    with pytest.raises(InvalidInput, match="NaN"):
        loads('{"a": NaN}')
    with pytest.raises(InvalidInput, match="malformed"):
        loads('{"a": ')


def test_peract2_round_trip(example):
    p = proposal_from_dict(example)
    a = to_peract2(p.left.pose, p.left.gripper, p.right.pose, p.right.gripper)
    assert a.shape == (p.T, 18)
    np.testing.assert_array_equal(a[:, :7], p.right.pose)  # right arm first
    np.testing.assert_array_equal(a[:, 9:16], p.left.pose)
    back = from_peract2(a)
    np.testing.assert_allclose(back["left"]["pose"], p.left.pose, atol=1e-12)
    np.testing.assert_array_equal(back["right"]["gripper"], (p.right.gripper > 0.5).astype(float))
    arrays = proposal_to_arrays(p)
    assert arrays["targets"].shape == (p.T, 2, 7) and arrays["q0"].shape == (12,)
