"""The ``alfredfc`` command line: one sub-command per module of ``alfredfc.commands``.

Each command module defines ``add_arguments(parser)`` and ``run(args) -> int`` and imports the heavy library
code (torch, cv2) inside ``run`` so that ``alfredfc --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# (command name, module under alfredfc.commands, one-line help)
COMMANDS: list[tuple[str, str, str]] = [
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="alfredfc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name, help_text in COMMANDS:
        module = importlib.import_module(f"alfredfc.commands.{module_name}")
        command_parser = sub.add_parser(name, help=help_text, description=module.__doc__)
        module.add_arguments(command_parser)
        command_parser.set_defaults(run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
