"""``rotri-exec eval``'s table explains itself: a legend entry (and a docstring line) for every
column the table prints; the legend is printed under the table; a progress bar on a terminal only."""

import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios

from policy.evaluation import metrics
from policy.evaluation.metrics import legend, table

EVAL = ["eval", "--task", "lift_ball", "--checkpoint", "expert", "--episodes", "2", "--seed", "1000",
        "--max-decisions", "1"]


def _summary() -> dict:
    """A summary with every rate present (the table prints whatever keys it reads)."""
    shares = {"unchanged": 0.5, "projected": 0.2, "replanned": 0.1, "infeasible": 0.1, "rejected": 0.1,
              "ik_only": 0.0}
    m = {"success_rate": 0.5, "episodes": 2, "decisions": 10, "outcome_shares": shares, "world_drops": 1,
         "policy_ms_mean": 12.0, "planning_ms_mean": 34.0}
    m.update({k: 0.25 for k in ("raw_collision_rate", "raw_closure_drift_rate", "raw_drop_rate",
                                "executed_collision_rate", "executed_closure_drift_rate", "executed_drop_rate")})
    return m


def _legend_headers(text: str) -> list[str]:
    """The column names of a legend: the first field of each entry line (continuations are indented further)."""
    entries = [ln for ln in text.splitlines() if re.match(r"^  \S", ln)]
    return [re.split(r"\s{2,}", ln.strip(), maxsplit=1)[0] for ln in entries]


def test_the_legend_names_every_column_the_table_prints_in_order():
    head = table({"lift_tray/executor": _summary()}).splitlines()[0]
    names = [h for h in _legend_headers(legend()) if h != "-"]
    # the header line's words are exactly the legend's names, in order: a column added to the
    # table without a legend entry (or a legend entry without its column) fails here
    assert head.split() == " ".join(names).split()
    assert len(set(names)) == len(names)
    for h in ("rawcol", "execlo", "wdrops", "plan ms"):
        assert h in names


def test_the_table_docstring_documents_every_column():
    head = table({"x": _summary()}).splitlines()[0]
    doc = metrics.table.__doc__
    for c in metrics.COLUMNS:
        assert f"``{c.header}``" in doc, f"column {c.header!r} is not in table()'s docstring"
        assert c.meaning.strip()
        assert c.header in head


def test_cells_line_up_under_their_headers():
    head, rule, row = table({"lift_tray/executor": _summary()}).splitlines()
    assert len(rule) == len(head) == len(row)
    # right-aligned columns end where their header ends
    for h, cell in (("succ", "50.0%"), ("wdrops", "1"), ("plan ms", "34")):
        end = head.index(h) + len(h)
        assert row[end - len(cell):end] == cell


def test_eval_prints_the_legend_under_the_table_and_no_bar_off_a_terminal(capsys):
    from rotri_exec.cli import main

    assert main(EVAL) == 0
    cap = capsys.readouterr()
    lines = cap.out.splitlines()
    assert lines[0].split()[:2] == ["run", "succ"] and lines[2].startswith("lift_ball/executor")
    i = lines.index("columns:")
    assert i == 3  # directly under the table (header, rule, one row)
    assert _legend_headers("\n".join(lines[i + 1:]))[:len(metrics.COLUMNS)] == [c.header for c in metrics.COLUMNS]
    # stderr is captured (no terminal): the episode lines, no bar
    assert "seed 1000:" in cap.err and "seed 1001:" in cap.err
    assert "ep/s" not in cap.err and "s/ep" not in cap.err and "\r" not in cap.err


def _on_a_terminal(extra: list[str]) -> str:
    """Run the eval CLI with stderr on a pseudo-terminal; returns what the terminal got."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))  # rows, columns
    proc = subprocess.Popen([sys.executable, "-m", "rotri_exec.cli", *EVAL, *extra], stdout=subprocess.DEVNULL,
                            stderr=slave, stdin=subprocess.DEVNULL)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait(timeout=300) == 0
    return b"".join(chunks).decode(errors="replace")


def test_a_terminal_gets_a_progress_bar_unless_no_progress():
    tty = _on_a_terminal([])
    assert "lift_ball:" in tty and "2/2" in tty and "success=" in tty
    assert "seed 1001:" in tty
    quiet = _on_a_terminal(["--no-progress"])
    assert "seed 1001:" in quiet and "success=" not in quiet and "2/2" not in quiet
