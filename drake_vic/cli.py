"""The ``drake-vic`` command."""

from __future__ import annotations

import argparse
import sys

from drake_vic import __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-vic",
        description="Passivity-based variable impedance control of periodic wiping tasks "
        "(Dalle Vedove et al.) on a simulated UR5e in Drake.",
    )
    parser.add_argument("--version", action="version", version=f"drake-vic {__version__}")
    parser.add_subparsers(dest="command", metavar="COMMAND")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
