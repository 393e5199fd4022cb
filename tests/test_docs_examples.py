"""Every fenced example in README.md and docs/*.md runs as written.

Each fenced block is one test case, by its info string:

- ``yaml``: loaded by ``ExecutorConfig.from_yaml`` (an unknown key fails);
- ``json``: parsed by the matching reader, chosen by its ``format`` field (``rotri-proposal/1``:
  ``proposal_from_dict``; ``rotri-plan/1`` and ``rotri-report/1``: the pydantic wire models);
  without a ``format``, an ``ExecutorConfig`` dict;
- ``python``: run by the venv's Python in a subprocess from the repository root;
- ``sh``: run by ``bash -e -o pipefail`` from the repository root with the venv's ``bin`` first
  on the PATH; it must exit 0, or N where the block is preceded by ``<!-- exit: N -->``;
- ``text``: output, usage or a layout; not run.

Markers, HTML comments on the lines right before a fence: ``<!-- slow -->`` (the case is marked
slow), ``<!-- exit: N -->``, ``<!-- not-run: reason -->`` (not run; the reason is required and such
blocks are kept few). Any other info string, or none, fails ``test_every_block_is_classified``.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUNNABLE = {"sh": "sh", "bash": "sh", "python": "python", "yaml": "yaml", "json": "json"}
NOT_RUN_KINDS = {"text"}
MAX_NOT_RUN = 5  # not-run blocks must stay the exception
TIMEOUT_S = 600

FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<ticks>`{3,})(?P<info>[^`]*)$")
MARKER = re.compile(r"^\s*<!--\s*(?P<key>slow|exit|not-run)\s*(?::\s*(?P<value>.*?))?\s*-->\s*$")


@dataclass
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    info: str
    code: str
    markers: dict = field(default_factory=dict)

    @property
    def kind(self) -> str | None:
        return RUNNABLE.get(self.info) or (self.info if self.info in NOT_RUN_KINDS else None)

    @property
    def id(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}:{self.info or 'none'}"


def extract(text: str, path: Path) -> list[Block]:
    """The fenced blocks of a markdown text, with the markers on the lines right before each."""
    lines = text.splitlines()
    blocks: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, ticks, info = m["indent"], m["ticks"], m["info"].strip().split(" ")[0]
        markers: dict = {}
        j = i - 1
        while j >= 0 and (mk := MARKER.match(lines[j])):
            markers[mk["key"]] = (mk["value"] or "").strip()
            j -= 1
        body = []
        k = i + 1
        while k < len(lines) and not re.match(rf"^[ \t]*{ticks}\s*$", lines[k]):
            body.append(lines[k].removeprefix(indent))
            k += 1
        if k == len(lines):
            raise AssertionError(f"{path}:{i + 1}: unclosed code fence")
        blocks.append(Block(path, i + 1, info, textwrap.dedent("\n".join(body)) + "\n", markers))
        i = k + 1
    return blocks


def all_blocks() -> list[Block]:
    return [b for p in DOC_FILES for b in extract(p.read_text(), p)]


def env() -> dict:
    e = dict(os.environ)
    e["PATH"] = f"{BIN}{os.pathsep}{e.get('PATH', '')}"
    e.setdefault("PYTHONUNBUFFERED", "1")
    return e


def run_process(argv: list[str], expected: int, what: str) -> None:
    """Run ``argv`` from the repository root in its own process group; kill what is left after."""
    proc = subprocess.Popen(argv, cwd=ROOT, env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        pytest.fail(f"{what} ran past {TIMEOUT_S} s:\n{out[-4000:]}")
    finally:
        try:  # a server or worker the example started in the background
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    assert proc.returncode == expected, (f"{what} exited {proc.returncode}, expected {expected}:\n"
                                         f"{out[-4000:]}")


def run_yaml(code: str, tmp_path: Path) -> None:
    from rotri_exec.config import ExecutorConfig

    f = tmp_path / "config.yaml"
    f.write_text(code)
    ExecutorConfig.from_yaml(f)  # raises ConfigError on an unknown key or a bad value


def run_json(code: str) -> None:
    from rotri_exec.config import ExecutorConfig
    from rotri_exec.formats import loads, proposal_from_dict
    from rotri_exec.service import models

    d = loads(code)
    fmt = d.get("format") if isinstance(d, dict) else None
    if fmt == "rotri-proposal/1":
        models.Proposal.model_validate(d)
        proposal_from_dict(d)
    elif fmt == "rotri-plan/1":
        models.Plan.model_validate(d)
    elif fmt == "rotri-report/1":
        models.Report.model_validate(d)
    elif fmt is None and isinstance(d, dict):
        ExecutorConfig.from_dict(d)
    else:
        raise AssertionError(f"no reader for a JSON example of format {fmt!r}")


def run_block(block: Block, tmp_path: Path) -> None:
    expected = int(block.markers.get("exit") or 0)
    if block.kind == "yaml":
        run_yaml(block.code, tmp_path)
    elif block.kind == "json":
        run_json(block.code)
    elif block.kind == "python":
        run_process([sys.executable, "-c", block.code], expected, block.id)
    elif block.kind == "sh":
        run_process(["bash", "-e", "-o", "pipefail", "-c", block.code], expected, block.id)
    else:
        raise AssertionError(f"{block.id}: not a runnable block")


def _cases():
    for b in all_blocks():
        if b.kind not in RUNNABLE.values() or "not-run" in b.markers:
            continue
        marks = [pytest.mark.slow] if "slow" in b.markers else []
        yield pytest.param(b, id=b.id, marks=marks)


@pytest.fixture(scope="module", autouse=True)
def fresh_outputs():
    """The examples write under out/docs and out/readme; each run starts from none (as a fresh clone)."""
    import shutil

    for d in ("out/docs", "out/readme"):
        shutil.rmtree(ROOT / d, ignore_errors=True)


@pytest.mark.parametrize("block", list(_cases()))
def test_example_runs(block: Block, tmp_path: Path):
    run_block(block, tmp_path)


def test_every_block_is_classified():
    blocks = all_blocks()
    assert len(blocks) > 20, "the extractor found too few blocks"
    unknown = [b.id for b in blocks if b.kind is None]
    assert not unknown, f"fenced blocks need an info string among {sorted(RUNNABLE) + sorted(NOT_RUN_KINDS)}: {unknown}"
    not_run = [b for b in blocks if "not-run" in b.markers]
    assert all(b.markers["not-run"] for b in not_run), "a not-run marker needs a reason"
    assert all(b.kind in RUNNABLE.values() for b in not_run), "not-run is for runnable blocks (use text for output)"
    assert len(not_run) <= MAX_NOT_RUN, f"too many not-run blocks: {[b.id for b in not_run]}"
    misplaced = [b.id for b in blocks if b.markers and b.kind not in RUNNABLE.values()]
    assert not misplaced, f"markers on blocks that are not run: {misplaced}"


def test_each_kind_is_present():
    kinds = {b.kind for b in all_blocks() if "not-run" not in b.markers}
    assert {"sh", "python", "yaml", "json"} <= kinds


def test_readme_is_a_front_door():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    for page in ("architecture", "pipeline", "formats", "checks", "service", "audit", "tasks", "policy", "results"):
        assert (ROOT / "docs" / f"{page}.md").is_file()
        assert f"docs/{page}.md" in text, f"README does not link docs/{page}.md"


def test_links_resolve():
    broken = []
    for p in DOC_FILES:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", p.read_text()):
            if "://" not in target and not (p.parent / target).exists():
                broken.append(f"{p.relative_to(ROOT)} -> {target}")
    assert not broken, broken


# ---- the runner itself fails where it should ------------------------------------------------


def _one(md: str) -> Block:
    (block,) = extract(md, ROOT / "README.md")
    return block


def test_runner_rejects_an_unknown_yaml_key(tmp_path: Path):
    from rotri_exec.exceptions import ConfigError

    with pytest.raises(ConfigError, match="time_budget_s"):
        run_block(_one("```yaml\nplanning: {time_budget_s: 1.0}\n```\n"), tmp_path)


def test_runner_rejects_a_bad_json_proposal(tmp_path: Path):
    from rotri_exec.exceptions import InvalidInput

    bad = {"format": "rotri-proposal/1", "state": {"q": [0.0] * 11}, "dense": {}}
    with pytest.raises((InvalidInput, ValueError)):
        run_block(_one(f"```json\n{json.dumps(bad)}\n```\n"), tmp_path)
    with pytest.raises(AssertionError, match="no reader"):
        run_block(_one('```json\n{"format": "rotri-nothing/1"}\n```\n'), tmp_path)


def test_runner_fails_a_failing_command_and_checks_the_documented_code(tmp_path: Path):
    with pytest.raises(AssertionError, match="exited 2, expected 0"):
        run_block(_one("```sh\nrotri-exec demos --task nope --episodes 1 --no-progress\n```\n"), tmp_path)
    run_block(_one("<!-- exit: 3 -->\n```sh\ntrue\nexit 3\n```\n"), tmp_path)
    with pytest.raises(AssertionError, match="exited 1"):
        run_block(_one("```python\nraise SystemExit(1)\n```\n"), tmp_path)


def test_extractor_reads_indented_fences_and_markers():
    md = "1. step\n\n   <!-- slow -->\n   <!-- exit: 1 -->\n   ```sh\n   false\n   ```\n"
    b = _one(md)
    assert (b.kind, b.code, b.markers) == ("sh", "false\n", {"slow": "", "exit": "1"})
