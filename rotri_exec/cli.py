"""The ``rotri-exec`` command line.

Each subcommand lives in ``rotri_exec/commands/<name>.py`` with two functions:
``add_parser(subparsers)`` and ``run(args) -> int``. Exit codes: 0 feasible / success,
1 infeasible, 2 bad input. Logging goes to stderr; results to stdout or files.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys

from rotri_exec.exceptions import RotriError

# Command packages: the executor's own, then the policy's (train, eval, demos). The CLI
# is the application layer: it finds the policy's commands by name at run time, so the
# rotri_exec library itself never imports policy or torch.
COMMAND_PACKAGES = ("rotri_exec.commands", "policy.commands")

EXIT_OK, EXIT_INFEASIBLE, EXIT_BAD_INPUT = 0, 1, 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rotri-exec",
        description="Planning-integrated executor for dual xArm6 (RoTri-Diff proposals -> safe, timed plans).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  rotri-exec demo\n  rotri-exec check examples/proposal_tray_lift.json\n"
               "  rotri-exec plan examples/proposal_tray_lift.json -o plan.json",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-vv: debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for pkg_name in COMMAND_PACKAGES:
        try:
            pkg = importlib.import_module(pkg_name)
        except ImportError:
            continue
        for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
            if info.name.startswith("_"):
                continue
            mod = importlib.import_module(f"{pkg_name}.{info.name}")
            p = mod.add_parser(sub)
            p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)]
    logging.basicConfig(level=level, stream=sys.stderr, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "_run", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(args._run(args))
    except RotriError as exc:
        print(f"rotri-exec {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
