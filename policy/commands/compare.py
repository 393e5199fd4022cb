"""``rotri-exec compare``: the paper's comparison table from closed-loop results files."""

from __future__ import annotations

import argparse
import glob
import json
from dataclasses import asdict

from rotri_exec.exceptions import InvalidInput


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "compare", help="success table over variants, tasks and training seeds (the paper's Table II form)",
        description="Merges rotri-eval/1 results files (an evaluation split over several runs counts once), "
                    "reads each checkpoint's variant (full / ablation) and training seed from its own files, "
                    "and prints success mean ± std over training seeds per variant and task (markdown).",
        epilog="examples:\n  rotri-exec compare 'runs/*/test_*/eval_lift_tray_*.json'\n"
               "  rotri-exec compare runs/abl_off/test_a/eval_lift_tray_executor.json runs/abl_off/test_b/eval_lift_tray_executor.json --json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", nargs="+", help="results files or quoted glob patterns")
    p.add_argument("--json", action="store_true", help="print the merged evaluations as JSON instead")
    return p


def run(args) -> int:
    from policy.evaluation.compare import load, markdown  # CLI start-up: the results reader

    paths = []
    for pattern in args.results:
        hits = sorted(glob.glob(pattern)) if any(c in pattern for c in "*?[") else [pattern]
        if not hits:
            raise InvalidInput("results", f"{pattern}: no such file (expected eval_<task>_<mode>.json from rotri-exec eval --out)")
        paths += hits
    evals = load(paths)
    if args.json:
        print(json.dumps([asdict(e) | {"success_rate": e.success_rate} for e in evals], indent=1))
    else:
        print(markdown(evals))
    return 0
