"""Resumable audit state on disk: ``REPORT_DIR/audit.json`` + ``REPORT_DIR/results.jsonl``.

Every finished episode is appended to ``results.jsonl`` as one JSON line and flushed at
once, so nothing is held in memory and an interrupted audit loses at most the episodes in
flight. On resume the file is read line by line for the ids already done; a torn last line
(the process was killed mid-write) is cut off. ``audit.json`` records the configuration:
resuming with another one is refused (the results would mix two configurations).
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Iterator
from pathlib import Path

from rotri_exec.audit.findings import AUDIT_FORMAT, EpisodeAudit
from rotri_exec.exceptions import ConfigError

log = logging.getLogger(__name__)

RESULTS = "results.jsonl"
MANIFEST = "audit.json"
FSYNC_EVERY_S = 2.0


class ResultStore:
    """Append-only store of episode audits in a report folder.

    Args:
        out_dir: the report folder (created).
        config: the audit configuration as a JSON-able dict (stored, compared on resume).
        restart: discard earlier results instead of resuming.
    """

    def __init__(self, out_dir: str | Path, config: dict, restart: bool = False):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / RESULTS
        manifest = self.dir / MANIFEST
        if restart:
            self.path.unlink(missing_ok=True)
        if manifest.exists() and self.path.exists() and not restart:
            old = json.loads(manifest.read_text()).get("config")
            if old != json.loads(json.dumps(config)):
                raise ConfigError(f"{self.dir} holds an audit with another configuration ({old}); "
                                  f"use another --out folder or --restart")
        manifest.write_text(json.dumps({"format": AUDIT_FORMAT, "config": config,
                                        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}, indent=1))
        self.done: set[str] = self._scan()
        self.n_resumed = len(self.done)
        self._f = open(self.path, "a", encoding="utf-8")
        self._last_sync = time.monotonic()

    def _scan(self) -> set[str]:
        """Ids already in results.jsonl; cuts a torn trailing line."""
        done: set[str] = set()
        if not self.path.exists():
            return done
        good = 0
        with open(self.path, "rb") as f:
            for raw in f:
                if not raw.endswith(b"\n"):
                    break
                try:
                    done.add(json.loads(raw)["id"])
                except (ValueError, KeyError):
                    break
                good += len(raw)
        if good != self.path.stat().st_size:
            log.warning("%s: dropping a torn record at byte %d (interrupted write)", self.path, good)
            with open(self.path, "r+b") as f:
                f.truncate(good)
        return done

    def append(self, audit: EpisodeAudit | dict) -> None:
        d = audit.to_dict(series=False) if isinstance(audit, EpisodeAudit) else audit
        self._f.write(json.dumps(d, allow_nan=False) + "\n")
        self._f.flush()
        self.done.add(d["id"])
        now = time.monotonic()
        if now - self._last_sync > FSYNC_EVERY_S:
            os.fsync(self._f.fileno())
            self._last_sync = now

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def iter_results(out_dir: str | Path) -> Iterator[dict]:
    """Stream the episode audits of a report folder, one dict at a time."""
    path = Path(out_dir) / RESULTS
    if not path.exists():
        return
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.endswith("\n"):
                yield json.loads(line)
