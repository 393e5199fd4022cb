"""The input boundary: bytes, text or a file -> validated JSON, or InvalidInput naming the field.

One place for what the CLI (``check``, ``plan``, ``view``) and the HTTP service accept:

1. size: a file over :data:`MAX_FILE_BYTES` (the service has its own body limit);
2. text: UTF-8 (an invalid byte is named by its offset);
3. JSON: nested at most :data:`MAX_DEPTH` deep, no ``NaN`` / ``Infinity`` literals, integers
   of at most :data:`MAX_INT_DIGITS` digits (Python's own limit), floats that fit a double
   (``1e400`` is refused, not read as infinity); each refusal names the field it was found in;
4. the proposal's model (:class:`rotri_exec.service.models.Proposal`, strict): numbers are
   JSON numbers (no strings, no booleans), in physically sensible ranges
   (:data:`DT_MIN_S` <= dt <= :data:`DT_MAX_S`, every pose coordinate within
   :data:`WORKSPACE_BOUND_M`), at most ``max_steps`` dense steps
   (:attr:`rotri_exec.config.ExecutorConfig.max_steps`).

Everything malformed becomes :class:`~rotri_exec.exceptions.InvalidInput` (413-worthy sizes
:class:`~rotri_exec.exceptions.BodyTooLarge`); nothing else escapes.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from rotri_exec.config import ExecutorConfig
from rotri_exec.exceptions import BodyTooLarge, InvalidInput, ObjectNotFound, ValidationErrors
from rotri_exec.limits import DT_MAX_S, DT_MIN_S, JOINT_BOUND_RAD, WORKSPACE_BOUND_M  # noqa: F401 (public here)
from rotri_exec.service.models import Proposal as ProposalModel

MAX_DEPTH = 32  # a proposal nests 5 deep (dense.left.pose[i][j]); pointflow 4
MAX_INT_DIGITS = 4300  # Python's default int-string limit (sys.get_int_max_str_digits)
MAX_FILE_BYTES = 64 * 1024 * 1024
JSON_TYPES = ("application/json",)

# a JSON string literal (escapes included), for finding the brackets outside strings
_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)
_NOT_BRACKET = bytes(sorted(set(range(256)) - set(b"[]{}")))
_BIG_EXPONENT = re.compile(rb"[eE][+-]?0*[0-9]{3}")


def _suspect(raw: bytes) -> bool:
    """Whether a number may overflow a double or pass the int-digit limit: a 3-digit exponent
    or a run of 300 digits. Only then are numbers parsed one by one in Python (3x slower)."""
    import numpy as np

    if _BIG_EXPONENT.search(raw):
        return True
    digit = np.frombuffer(raw, np.uint8)
    other = np.flatnonzero((digit < 48) | (digit > 57))
    runs = np.diff(np.concatenate(([-1], other, [len(digit)]))) - 1
    return bool(len(runs) and runs.max() >= 300)


def field_name(loc) -> str:
    """A location ``("dense", "left", "pose", 3, 2)`` as the dotted field ``dense.left.pose[3][2]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def loc_of(field: str) -> list:
    """The inverse of :func:`field_name`: ``dense.left.pose[3][2]`` -> ``["dense", "left", "pose", 3, 2]``."""
    out: list = []
    for part in field.split("."):
        name, *idx = part.split("[")
        if name:
            out.append(name)
        out.extend(int(i.rstrip("]")) if i.rstrip("]").isdigit() else i.rstrip("]") for i in idx)
    return out


class _Refused:
    """A literal the decoder refused (too many digits, out of the float range, NaN):
    kept in place so that the walk can name the field it stands in."""

    __slots__ = ("text", "why")

    def __init__(self, text: str, why: str):
        self.text, self.why = text, why


def _depth(raw: bytes) -> int:
    """Deepest nesting of ``[`` / ``{`` outside string literals."""
    import numpy as np

    brackets = np.frombuffer(_STRING.sub(b"", raw).translate(None, _NOT_BRACKET), np.uint8)
    if len(brackets) == 0:
        return 0
    # bit 1 is set in "[" (0x5b) and "{" (0x7b), clear in "]" (0x5d) and "}" (0x7d)
    step = ((brackets >> 1) & 1).view(np.int8) * np.int8(2) - np.int8(1)
    return int(np.cumsum(step, dtype=np.int32).max())


def _locate(data: Any) -> tuple[str, _Refused] | None:
    """(dotted field, refused literal) of the first refused literal in ``data``, else None."""
    stack: list[tuple[Any, tuple]] = [(data, ())]
    while stack:
        node, path = stack.pop()
        if isinstance(node, _Refused):
            return field_name(path) or "body", node
        if isinstance(node, dict):
            stack.extend((v, path + (k,)) for k, v in reversed(list(node.items())))
        elif isinstance(node, list):
            stack.extend((v, path + (i,)) for i, v in reversed(list(enumerate(node))))
    return None


def decode_json(data: bytes | str, what: str = "body") -> Any:
    """Strictly parse JSON text. ``what`` names the whole input in messages (``body``, a path).

    Raises:
        InvalidInput: naming the field (or ``what`` for the text as a whole).
    """
    if isinstance(data, str):
        text = data
        raw = data.encode("utf-8", "surrogatepass")
    else:
        raw = bytes(data)
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise InvalidInput(what, f"not valid UTF-8 (byte {exc.start}: {raw[exc.start:exc.start + 1]!r}); "
                                     "JSON must be UTF-8 text") from None
    if not text.strip():
        raise InvalidInput(what, "empty: expected a JSON object")
    depth = _depth(raw)
    if depth > MAX_DEPTH:
        raise InvalidInput(what, f"JSON nested {depth} deep; at most {MAX_DEPTH} levels are accepted")
    refused: list[_Refused] = []

    def parse_int(s: str):
        if len(s.lstrip("-")) > MAX_INT_DIGITS:
            refused.append(_Refused(s, f"an integer of {len(s.lstrip('-'))} digits exceeds the limit of "
                                       f"{MAX_INT_DIGITS} digits"))
            return refused[-1]
        return int(s)

    def parse_float(s: str):
        v = float(s)
        if v in (float("inf"), float("-inf")):
            refused.append(_Refused(s, f"{s[:40]} is outside the range of a double (not a finite number)"))
            return refused[-1]
        return v

    def parse_constant(s: str):
        refused.append(_Refused(s, f"{s} is not a valid number (NaN and infinities are rejected)"))
        return refused[-1]

    hooks = {"parse_int": parse_int, "parse_float": parse_float} if _suspect(raw) else {}
    try:
        out = json.loads(text, parse_constant=parse_constant, **hooks)
    except json.JSONDecodeError as exc:
        raise InvalidInput(what, f"malformed JSON: {exc}") from None
    except RecursionError:  # not reached below MAX_DEPTH; kept so that no RecursionError escapes
        raise InvalidInput(what, f"JSON nested too deep; at most {MAX_DEPTH} levels are accepted") from None
    if refused:
        found = _locate(out)
        field, lit = found if found else (what, refused[0])
        raise InvalidInput(field, lit.why)
    return out


def read_bytes(path: str | Path, what: str | None = None, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of a file (``-``: standard input), at most ``limit`` of them."""
    what = what or str(path)
    try:
        if str(path) == "-":
            data = sys.stdin.buffer.read(limit + 1)
        else:
            with open(path, "rb") as f:
                data = f.read(limit + 1)
    except OSError as exc:
        raise InvalidInput(what, f"cannot read {path}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise BodyTooLarge(what, f"larger than the limit of {limit} bytes")
    return data


def load_json_file(path: str | Path, what: str | None = None) -> Any:
    """Read and strictly parse a JSON file (``-``: standard input)."""
    return decode_json(read_bytes(path, what), what or str(path))


def _got(value: Any) -> str:
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, str):
        return f"{value[:40]!r} (a string)"
    if isinstance(value, (dict, list)):
        return f"a JSON {'object' if isinstance(value, dict) else 'array'}"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _errors(exc) -> list[dict]:
    out = []
    for e in exc.errors(include_url=False):
        raw_loc = tuple(e.get("loc", ()))
        # a tagged union (the shape) puts its tag in the location: keep the wire path
        tag = ("shape",)
        loc = [x for i, x in enumerate(raw_loc) if not (i > 0 and raw_loc[i - 1] in tag and x in ("box", "cylinder", "sphere"))]
        field = field_name(loc) or "body"
        loc = [str(x) if not isinstance(x, int) else x for x in loc]
        msg = e.get("msg", "invalid")
        if "input" in e and e.get("type") not in ("missing",):
            msg = f"{msg}; got {_got(e['input'])}"
        out.append({"loc": loc, "field": field, "msg": msg})
    return out


def _steps(data: dict, max_steps: int) -> None:
    dense = data.get("dense")
    if not isinstance(dense, dict):
        return
    for arm in ("left", "right"):
        a = dense.get(arm)
        if isinstance(a, dict):
            for key in ("pose", "gripper"):
                seq = a.get(key)
                if isinstance(seq, list) and len(seq) > max_steps:
                    raise InvalidInput(f"dense.{arm}.{key}", f"{len(seq)} steps exceed the limit of {max_steps} "
                                                             "(ExecutorConfig.max_steps)")


def check_proposal_dict(data: Any, max_steps: int | None = None, what: str = "body") -> dict:
    """Validate a decoded ``rotri-proposal/1`` against its strict model (types, ranges,
    step limit) and return it as it was given.

    Raises:
        ValidationErrors: every failing field (``field`` / ``message`` are the first's).
    """
    if not isinstance(data, dict):
        raise InvalidInput(what, f"must be a JSON object (a rotri-proposal/1) sent as Content-Type: "
                                 f"application/json; got {_got(data)}")
    if max_steps is None:
        max_steps = ExecutorConfig().max_steps
    _steps(data, max_steps)
    try:
        ProposalModel.model_validate(data, strict=True)
    except ValidationError as exc:
        raise ValidationErrors(_errors(exc)) from None
    return data


def check_object_names(proposal, scene) -> None:
    """The proposal's ``object`` is in the scene it is planned in (the robot's default scene
    where the proposal has none)."""
    if proposal.object is not None and proposal.object not in scene.names:
        raise ObjectNotFound(proposal.object, scene.names, field="object")


def output_path(path: str | Path | None, field: str = "--out") -> Path | None:
    """Check before any work that ``path`` can be written: its folder exists and is writable,
    and it is no folder itself."""
    if path is None or str(path) == "-":
        return None
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise InvalidInput(field, f"{path} is a directory, expected a file path")
    if not parent.is_dir():
        raise InvalidInput(field, f"cannot write {path}: the directory {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise InvalidInput(field, f"cannot write {path}: permission denied")
    return p
