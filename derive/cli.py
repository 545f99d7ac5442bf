"""Command line: slamjac generate | check | audit | list (see DESIGN.md, "Command line")."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jinja2

from .codegen import driver
from .kernel import SpecError

DEFAULT_OUT = Path("generated")


class Progress:
    """Per-family progress and timing on stderr: a bar redrawn in place on a terminal,
    one plain line per step otherwise (logs, CI). driver.build_outputs calls step()."""

    WIDTH = 24

    def __init__(self, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.drawn = False

    def step(self, done: int, total: int, text: str) -> None:
        if self.tty:
            filled = self.WIDTH * done // max(total, 1)
            bar = "#" * filled + "-" * (self.WIDTH - filled)
            # \r and erase-to-end-of-line: the bar is redrawn in place
            self.stream.write(f"\r[{bar}] {done}/{total} {text}\x1b[K")
            self.drawn = True
            if done == total:
                self._end_line()
        else:
            self.stream.write(f"slamjac: [{done}/{total}] {text}\n")
        self.stream.flush()

    def say(self, text: str) -> None:
        self._end_line()
        self.stream.write(f"slamjac: {text}\n")
        self.stream.flush()

    __call__ = say

    def _end_line(self) -> None:
        if self.drawn:
            self.stream.write("\n")
            self.drawn = False


def _jobs(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid job count {text!r} (a whole number ≥ 1)") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"invalid job count {value} (a whole number ≥ 1)")
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message):            # one line and exit 2, like every other bad input
        self.exit(2, f"slamjac: error: {message}\n")


class _Version(argparse.Action):
    """--version: the version and the hash of the sources (derive/provenance.py), computed
    only when asked for."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from .provenance import provenance
        sys.stdout.write(provenance() + "\n")
        parser.exit(0)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="slamjac", description="Derive, audit and generate SLAM error kernels.")
    p.add_argument("--version", action=_Version,
                   help="print the version and the hash of the sources generation reads, and exit")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    g = sub.add_parser("generate", help="derive, audit and emit everything")
    g.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (default: generated)")
    g.add_argument("--only", nargs="+", metavar="NAME", help="only these kernels or families")
    g.add_argument("--quiet", action="store_true", help="no progress on stderr")
    g.add_argument("-j", "--jobs", type=_jobs, default=None, metavar="N",
                   help="derive and audit the families in N parallel processes (default: the "
                        f"CPUs available, at most {driver.MAX_DEFAULT_JOBS}; the output is the "
                        "same for every N)")
    c = sub.add_parser("check", help="fail if generated/ is not what derive/ and templates/ produce")
    c.add_argument("--out", type=Path, default=DEFAULT_OUT, help="folder to check (default: generated)")
    c.add_argument("-j", "--jobs", type=_jobs, default=None, metavar="N",
                   help="derive and audit the families in N parallel processes (default: as "
                        "for generate)")
    a = sub.add_parser("audit", help="print the audit of the notes' hand formulas")
    a.add_argument("--json", action="store_true", help="print audit.json instead of a table")
    l = sub.add_parser("list", help="list the kernels")
    l.add_argument("--json", action="store_true", help="one JSON object per kernel")
    return p


def _template_location(exc: Exception) -> str:
    """file:line of a template error, relative to the template folder. Syntax errors carry
    it; errors raised while rendering (an undefined variable) are found in the traceback,
    where Jinja2 puts the template's own file and line."""
    from .codegen.render import template_dir
    where = getattr(exc, "filename", None) or getattr(exc, "name", None)
    line = getattr(exc, "lineno", None)
    tb = exc.__traceback__
    while tb is not None:
        if tb.tb_frame.f_code.co_filename.endswith(".j2"):
            where, line = tb.tb_frame.f_code.co_filename, tb.tb_lineno
        tb = tb.tb_next
    if not where:
        return "(unknown)"
    try:
        where = str(Path(where).resolve().relative_to(template_dir().resolve()))
    except ValueError:
        pass
    return f"{where}:{line}" if line else where


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    progress = None if getattr(args, "quiet", False) else Progress()
    try:
        if args.command == "generate":
            start = time.perf_counter()
            files = driver.generate(args.out, args.only, progress, args.jobs)
            if progress:
                progress.say(f"wrote {len(files)} files to {args.out} in {time.perf_counter() - start:.1f} s")
            return 0
        if args.command == "check":
            stale = driver.check(args.out, jobs=args.jobs)
            if stale:
                print(f"slamjac check: {len(stale)} file(s) out of date in {args.out} "
                      f"(run 'slamjac generate'):")
                for name in stale:
                    print(f"  {name}")
                return 1
            print(f"slamjac check: {args.out} is up to date")
            return 0
        if args.command == "audit":
            from . import audit
            report = audit.run_audit()
            sys.stdout.write(audit.render_json(report) if args.json else audit.render_table(report))
            return 0
        if args.command == "list":
            results = [driver.build_family(f) for f in driver.select_families(None)]
            listing = driver.kernel_listing(results)
            if args.json:
                sys.stdout.write(json.dumps(listing, indent=2, ensure_ascii=False) + "\n")
            else:
                for k in listing:
                    outs = ", ".join(f"{o['name']} {'×'.join(map(str, o['shape']))}" for o in k["outputs"])
                    print(f"{k['name']:<32} {k['family']:<14} ops {k['op_count']:>5}  {outs}")
            return 0
    except (driver.PipelineError, SpecError) as exc:
        print(f"slamjac: error: {exc}", file=sys.stderr)
        return 2
    except jinja2.TemplateError as exc:
        print(f"slamjac: error: template {_template_location(exc)}: {exc.message}", file=sys.stderr)
        return 2
    except BrokenPipeError:              # e.g. `slamjac list | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        if isinstance(progress, Progress):
            progress._end_line()
        print("slamjac: interrupted; the output folder was left as it was", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":
    sys.exit(main())
