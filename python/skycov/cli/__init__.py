"""Command-line interface: ``skycov <command> …`` (``skycov --help`` lists the commands), one module
per command (:mod:`.atmosphere`, :mod:`.controllers`, :mod:`.jitter_map`, :mod:`.psf`, :mod:`.coverage`) and
:mod:`.common` for what they share. Bad input ends in one line, ``skycov COMMAND: error: …``,
naming the option or key, the value and what is allowed (exit code 2)."""

from __future__ import annotations

import argparse
import signal
import sys

from .. import __version__
from . import (
    atmosphere,
    controllers,
    coverage,
    jitter_map,
    jitter_table,
    noise_curves,
    psf,
    sensitivity,
    simulate,
    sweep,
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="skycov",
        description="Sky-coverage engine for laser-assisted AO (ELT/HARMONI LTAO first). "
        "Units: arcsec on sky, metres, mas for jitter; conventions in docs/conventions.md.",
    )
    p.add_argument("--version", action="version", version=f"skycov {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for command in (atmosphere, controllers, jitter_map, psf, coverage, noise_curves, simulate, sweep, sensitivity,
                    jitter_table):
        command.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    if argv is None and hasattr(signal, "SIGPIPE"):  # as a program: `skycov … | head` ends quietly
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"skycov {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the machine's refusal (disk full, permissions) after the checks: one line too
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(f"skycov {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"skycov {args.command}: interrupted (a re-run with --out resumes from the finished parts)",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
