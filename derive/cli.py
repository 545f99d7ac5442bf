"""Command line: slamjac generate | check | list | audit | verify (see DESIGN.md, "Command line",
and docs/command-line.md).

`list` and `audit` print an output folder's kernels.json and audit.json without deriving
anything (nor importing SymPy), so they answer at once; `--fresh` derives instead. The
pipeline (SymPy, Jinja2) is imported only by the commands that need it.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import gc
import json
import os
import re
import sys
import time
from pathlib import Path

# An output folder is recognised by this file, which lists what slamjac wrote there
# (derive/output.py: MARKER, previous_output).
MARKER_NAME = ".slamjac-output"
_PACKAGE = Path(__file__).resolve().parent


class UsageError(Exception):
    """A bad command line the parser cannot see (no --out outside the repository, a
    folder without kernels.json): one line, exit 2."""


def find_repository(start: Path | None = None) -> Path | None:
    """The slamjac repository `start` (default: the current folder) is in: the nearest
    folder upwards that holds derive/ and a pyproject.toml naming the project "slamjac";
    None outside one."""
    here = (start or Path.cwd()).resolve()
    for folder in (here, *here.parents):
        project = folder / "pyproject.toml"
        if (folder / "derive").is_dir() and project.is_file():
            try:
                text = project.read_text(encoding="utf-8")
            except (OSError, UnicodeError):
                continue
            if re.search(r'^\s*name\s*=\s*["\']slamjac["\']', text, re.MULTILINE):
                return folder
    return None


def default_output() -> Path:
    """generate's and check's folder when --out is not given: the repository's generated/."""
    repo = find_repository()
    if repo is None:
        raise UsageError("no --out given, and the current folder is not inside the slamjac repository "
                         "(whose generated/ is the default): give --out DIR")
    return repo / "generated"


def query_folder(out: Path | None) -> Path:
    """Where list and audit read kernels.json and audit.json: --out, else the repository's
    generated/ (when the current folder is inside it), else the copy that comes with the
    generator (an installed package's slamjac/generated/, or generated/ next to derive/)."""
    if out is not None:
        return out
    repo = find_repository()
    if repo is not None:
        return repo / "generated"
    for folder in (_PACKAGE / "generated", _PACKAGE.parent / "generated"):
        if (folder / "kernels.json").is_file():
            return folder
    raise UsageError("no kernels.json found (not inside the slamjac repository, and none came with "
                     "this installation): give --out DIR, or --fresh to derive")


def _read_output_file(folder: Path, name: str) -> str:
    path = folder / name
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        hint = (" (a partial run writes no audit: run a full 'slamjac generate', or use --fresh)"
                if name == "audit.json" else f" ({folder} is not a slamjac output folder; --fresh derives instead)")
        raise UsageError(f"{path} not found{hint}") from None
    except (OSError, UnicodeError) as exc:
        raise UsageError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None


def _parsed(folder: Path, name: str):
    text = _read_output_file(folder, name)
    try:
        return text, json.loads(text)
    except ValueError as exc:
        raise UsageError(f"{folder / name} is not valid JSON ({exc})") from None


class Progress:
    """Per-family progress and timing on stderr: a bar redrawn in place on a terminal,
    one plain line per step otherwise (logs, CI). pipeline.build_outputs calls step()."""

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


def _whole_number(what: str, minimum: int):
    """An argparse type: a whole number ≥ minimum, else one line "invalid <what> …"."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"invalid {what} {text!r} (a whole number ≥ {minimum})") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"invalid {what} {value} (a whole number ≥ {minimum})")
        return value
    return parse


_jobs = _whole_number("job count", 1)
_samples = _whole_number("sample count", 2)
_seed = _whole_number("seed", 0)


class _Parser(argparse.ArgumentParser):
    def error(self, message):            # one line and exit 2, like every other bad input
        self.exit(2, f"slamjac: error: {message}\n")


MAX_DEFAULT_JOBS = 4      # pipeline.MAX_DEFAULT_JOBS, not imported: `list` and `audit` stay light

EPILOG = f"""\
output folders:
  generate and check default to generated/ of the slamjac repository the current
  folder is in; anywhere else --out is required. generate writes only into a new or
  empty folder or into a slamjac output folder, recognised by its {MARKER_NAME} file
  (the list of files slamjac wrote there); a folder that is not empty and has no such
  file is refused and left untouched. Files slamjac did not write are kept.

list and audit print the output folder's kernels.json and audit.json at once (--out
DIR, else as above, else the copy that came with slamjac); --fresh derives instead.
verify checks the kernels of an output folder (--out DIR, else as for generate) on random
samples: Jacobians against finite differences, float32, the fused linearizations, and
with --cpp the C++ headers.
'slamjac' alone prints this help (exit 0). docs/command-line.md has the details."""


class _Version(argparse.Action):
    """--version: the version and the hash of the sources (derive/provenance.py), computed
    only when asked for."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from .provenance import provenance
        sys.stdout.write(provenance() + "\n")
        parser.exit(0)


def _jobs_option(parser, what: str) -> None:
    parser.add_argument("-j", "--jobs", type=_jobs, default=None, metavar="N",
                        help=f"{what} in N parallel processes (default: the CPUs available, at "
                             f"most {MAX_DEFAULT_JOBS}; the output is the same for every N)")


def _family_options(parser) -> None:
    parser.add_argument("--family", action="append", metavar="FILE",
                        help="a family file of your own (a .py file setting FAMILY and KERNELS, "
                             "docs/first-error-term.md), or a project family's name; repeat for "
                             "several. Only these families are generated, without the notes' "
                             "audit; --out is then required")
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help="read the families (and --out) from this slamjac.toml (default: "
                             "./slamjac.toml when it exists and no --family is given)")


def _no_cache_option(parser) -> None:
    parser.add_argument("--no-cache", action="store_true",
                        help="derive everything from scratch: neither read nor write the "
                             "derivation cache (.slamjac-cache/ in the source tree, or "
                             "SLAMJAC_CACHE_DIR; CI's check uses this)")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="slamjac", description="Derive, audit and generate SLAM error kernels.",
                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action=_Version,
                   help="print the version and the hash of the sources generation reads, and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    g = sub.add_parser("generate", help="derive, audit and emit everything (or --only some families)",
                       description="Derive, audit and emit every kernel, or --only some.")
    g.add_argument("--out", type=Path, default=None,
                   help="output folder: new, empty, or a slamjac output folder (it has "
                        f"{MARKER_NAME}); files slamjac did not write there are kept (default: "
                        "generated/ of the slamjac repository the current folder is in; "
                        "required elsewhere)")
    g.add_argument("--only", nargs="+", metavar="NAME",
                   help="only these kernels or families; kernels.json, the umbrella header and "
                        "__init__ then list their new entries next to the folder's others, and "
                        "the audit's files are left as they were")
    g.add_argument("--quiet", action="store_true", help="no progress on stderr")
    _family_options(g)
    _jobs_option(g, "derive and audit the families")
    _no_cache_option(g)
    c = sub.add_parser("check", help="compare an output folder with a fresh generation",
                       description="Regenerate in memory and compare with an output folder byte for "
                                   "byte; exit 1 listing the files that differ, are missing or extra.")
    c.add_argument("--out", type=Path, default=None,
                   help="folder to check (default: generated/ of the slamjac repository the "
                        "current folder is in; required elsewhere)")
    _family_options(c)
    _jobs_option(c, "derive and audit the families")
    _no_cache_option(c)
    for name, text, json_text in (
            ("list", "list the kernels (kernels.json)", "print kernels.json (one JSON object per kernel)"),
            ("audit", "print the audit of the notes' hand formulas (audit.json)",
             "print audit.json instead of a table")):
        q = sub.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".")
        q.add_argument("--json", action="store_true", help=json_text)
        if name == "audit":
            q.add_argument("--wrong", action="store_true",
                           help="print only the errata: the findings that are not correct, with the "
                                "wrong lines and the fix (lines of at most 160 characters)")
            q.add_argument("--family", action="append", metavar="FILE",
                           help="audit the HAND_FORMULAS of this family file of your own "
                                "(docs/first-error-term.md), or a project family's notes, now; "
                                "repeat for several. Exit 1 if a hand formula is not correct")
            q.add_argument("--config", type=Path, default=None, metavar="FILE",
                           help="audit the families of this slamjac.toml (default: ./slamjac.toml "
                                "when it exists and no --family is given)")
        q.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="read this output folder's file (default: generated/ of the slamjac "
                            "repository the current folder is in, else the copy that came with slamjac)")
        q.add_argument("--fresh", action="store_true",
                       help="derive now instead of reading the file (takes a minute or more)")
        q.add_argument("--quiet", action="store_true", help="no progress on stderr (with --fresh)")
        _jobs_option(q, "with --fresh: derive")
        _no_cache_option(q)
    v = sub.add_parser("verify", help="check the generated kernels of families numerically",
                       description="Check generated kernels on random samples: every Jacobian against "
                                   "finite differences on the manifold, batched against per-sample "
                                   "calls, float32 against float64, each fused linearization against "
                                   "the kernel's own J and the cost's finite differences, and with "
                                   "--cpp the C++ headers "
                                   "(compiled alone at -Werror, and against NumPy). Exit 1 on a failure.")
    v.add_argument("--family", action="extend", nargs="+", metavar="NAME_OR_FILE",
                   help="the families to verify: a project family's name or a family file of "
                        "your own, as generate took it (default: the families of --config or "
                        "./slamjac.toml, else every project family in the output folder)")
    v.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="read the families (and --out) from this slamjac.toml (default: "
                        "./slamjac.toml when it exists and no --family is given)")
    v.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="the output folder generation wrote (default: generated/ of the slamjac "
                        "repository the current folder is in; required elsewhere)")
    v.add_argument("--cpp", action="store_true",
                   help="also compile each C++ header alone and compare C++ with NumPy "
                        "(needs a C++17 compiler, $CXX or g++ or clang++, and Eigen 3)")
    v.add_argument("--samples", type=_samples, default=20, metavar="N",
                   help="random samples per kernel (default 20)")
    v.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seed of the samples (default 0; the same seed gives the same samples)")
    return p


def _verify(args, progress) -> int:
    """slamjac verify: the table of derive/verify/run.py, exit 1 if any check failed."""
    from .verify import run
    modules, out = _user_families(args, out_required=False)
    out = out if out is not None else default_output()
    start = time.perf_counter()
    try:
        families = list(modules.values()) if modules is not None else run.select_families(None, out)
        results = []
        for family in families:
            results += run.verify_family(family, out, samples=args.samples, seed=args.seed, cpp=args.cpp)
    except run.VerifyError as exc:
        raise UsageError(str(exc)) from None
    sys.stdout.write(run.render_table(results))
    failed = [r.name for r in results if not r.ok]
    skipped = sorted({r.checks.get("C++", "") for r in results} - {"ok", "-", ""})
    for note in skipped:
        if note.startswith("skipped"):
            print(f"slamjac verify: C++ checks {note}", file=sys.stderr)
    took = time.perf_counter() - start
    if failed:
        print(f"slamjac verify: {len(failed)} of {len(results)} kernels FAILED ({', '.join(failed)}) "
              f"in {took:.1f} s")
        return 1
    print(f"slamjac verify: {len(results)} kernel{'' if len(results) == 1 else 's'} of "
          f"{', '.join(f.FAMILY for f in families)} passed "
          f"in {took:.1f} s")
    return 0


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


def _print_listing(listing: list, as_json: str | None) -> None:
    if as_json is not None:
        sys.stdout.write(as_json)
        return
    for k in listing:
        outs = ", ".join(f"{o['name']} {'×'.join(map(str, o['shape']))}" for o in k["outputs"])
        print(f"{k['name']:<32} {k['family']:<14} ops {k['op_count']:>5}  {outs}")


def _audit_text(args, report) -> str:
    """`slamjac audit`'s table, or with --wrong the errata (derive/report.py)."""
    from .report import render_errata, render_table
    return render_errata(report) if args.wrong else render_table(report)


SYMPY_CACHE_SIZE = 1 << 16   # entries of each SymPy cache in a deriving command (SymPy's default: 1000)
GC_THRESHOLD = (50_000, 20, 100)   # the collector's, in a deriving command (Python's: 700, 10, 10)


def _prepare_to_derive() -> None:
    """Set a deriving command's process up for SymPy's workload; no result depends on it.

    SymPy is imported with caches of SYMPY_CACHE_SIZE entries (unless it is imported
    already, or the user's SYMPY_CACHE_SIZE says otherwise): a generation asks for the
    same derivatives, products and assumptions far more often than 1000 entries hold.
    The variable is set for the import only (SymPy reads it then), so no process this
    one starts inherits it. Then the objects imported so far are frozen out of the cyclic
    collector's scans and it runs less often (GC_THRESHOLD): expression trees hold no
    cycles, but every full collection walks them and the caches. The pool's workers are
    forked from this process and inherit both."""
    if "sympy" not in sys.modules and "SYMPY_CACHE_SIZE" not in os.environ:
        os.environ["SYMPY_CACHE_SIZE"] = str(SYMPY_CACHE_SIZE)
        try:
            import sympy  # noqa: F401
        finally:
            del os.environ["SYMPY_CACHE_SIZE"]
    _memoise_free_symbols()
    gc.freeze()
    gc.set_threshold(*GC_THRESHOLD)


FREE_SYMBOLS_CACHE_SIZE = 1 << 16   # expressions whose free symbols a deriving command keeps


def _memoise_free_symbols() -> None:
    """Make SymPy's generic ``Basic.free_symbols`` (the union of the arguments' free
    symbols) remember its result per expression, FREE_SYMBOLS_CACHE_SIZE at a time.

    SymPy recomputes it by a walk of the whole tree at every call, and every call of diff
    asks for it twice (Derivative.__new__), once per subexpression as the derivative
    recurses: a tenth of a generation. An expression is immutable and its free symbols
    are a function of its structure, so the remembered set (each caller gets a copy it
    may change) is the one the walk gives. Classes with their own free_symbols (Symbol,
    Derivative, Lambda, …) are untouched. Idempotent."""
    from sympy.core.basic import Basic
    plain = Basic.__dict__["free_symbols"]
    if getattr(plain.fget, "_slamjac_memoised", False):
        return
    remembered = functools.lru_cache(maxsize=FREE_SYMBOLS_CACHE_SIZE)(
        lambda expr: frozenset(plain.fget(expr)))

    def free_symbols(self):
        return set(remembered(self))
    free_symbols._slamjac_memoised = True
    free_symbols.__doc__ = plain.fget.__doc__
    Basic.free_symbols = property(free_symbols)


def _run(args, progress) -> int:
    if args.command == "audit" and args.json and args.wrong:
        raise UsageError("audit: --json prints every finding, --wrong the errata only: give one")
    if args.command == "audit":
        modules, _ = _user_families(args, out_required=False)
        if modules is not None:
            return _audit_families(args, modules)
    if args.command in ("list", "audit") and not args.fresh:
        folder = query_folder(args.out)
        if args.command == "list":
            text, listing = _parsed(folder, "kernels.json")
            _print_listing(listing, text if args.json else None)
        else:
            text, report = _parsed(folder, "audit.json")
            sys.stdout.write(text if args.json else _audit_text(args, report))
        return 0
    _prepare_to_derive()                 # every command from here on derives
    if args.command == "verify":
        return _verify(args, progress)
    if args.command in ("generate", "check"):
        return _generate_or_check(args, progress)
    from . import pipeline               # SymPy, Jinja2, every family
    names = pipeline.select_families(None)
    if args.command == "list":            # --fresh
        pipeline.check_templates(names)
        outputs, _ = pipeline.build_outputs(names, False, args.jobs, progress, not args.no_cache)
        listing = [entry for name in names for entry in outputs[name].listing]
        _print_listing(listing, json.dumps(listing, indent=2, ensure_ascii=False) + "\n" if args.json else None)
        return 0
    # audit --fresh: the audit's jobs alone (each derives what its formulas need)
    _, audit_files = pipeline.build_outputs([], True, args.jobs, progress, not args.no_cache)
    text = audit_files[Path("audit.json")]
    sys.stdout.write(text if args.json else _audit_text(args, json.loads(text)))
    return 0


def _where(module) -> str:
    """A family file as its messages name it: relative to the current folder when inside it."""
    path = Path(module.__file__).resolve()
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _audit_families(args, modules) -> int:
    """slamjac audit --family / slamjac.toml: the families' hand formulas (a user file's
    HAND_FORMULAS, derive/hand.py; a project family's derive/notes/ module), audited now by
    the project's engine and printed as `slamjac audit` prints audit.json. Exit 1 if one
    is not correct."""
    _prepare_to_derive()
    from . import audit, hand
    from .notes import families as notes_families
    shares, users, without, sources = [], {}, [], []
    for name, module in modules.items():
        if module.__name__.rpartition(".")[0].endswith(".errors"):      # a project family
            notes = notes_families().get(name)
            sources += [] if audit.SOURCE in sources else [audit.SOURCE]
        else:
            notes = hand.notes_module(module, _where(module))
            users.update({f.id: f for f in notes.FORMULAS} if notes is not None else {})
            sources += [f"hand formulas of {_where(module)}"] if notes is not None else []
        if notes is None:
            without.append(name)
            continue
        shares.append(audit.audit_module(notes))
    if not shares:
        raise UsageError(f"no hand formulas to audit: {', '.join(without)} set no HAND_FORMULAS "
                         "(docs/first-error-term.md, \"Audit your own hand formulas\")")
    report = audit.merge_audits(shares)
    report["source"] = "; ".join(sources)
    for finding in report["findings"]:
        formula = users.get(finding["id"])
        if formula is not None:
            finding.update(kernel=formula.kernel, output=formula.output, references=formula.references)
    if args.json:
        sys.stdout.write(audit.render_json(report))
    else:
        sys.stdout.write(_audit_text(args, report))
    wrong = [f["id"] for f in report["findings"] if f["verdict"] != "correct" and f["id"] in users]
    for name in without:
        print(f"slamjac audit: {name} sets no HAND_FORMULAS", file=sys.stderr)
    if wrong:
        print(f"slamjac audit: {len(wrong)} of {len(users)} hand formulas not correct "
              f"({', '.join(wrong)})", file=sys.stderr)
        return 1
    return 0


def _user_families(args, out_required: bool = True):
    """(the families' modules or None, the output folder or None) a generate, check or
    verify run names: --family, else --config, else ./slamjac.toml when it exists; None:
    the project's families. out_required: --family without an output folder is an error.
    Sets args.output_names: the (C++ namespace, Python package) of slamjac.toml, else the
    defaults."""
    from . import families
    names, out = args.family, args.out
    config = args.config
    args.output_names = (families.DEFAULT_NAMESPACE, families.DEFAULT_PACKAGE)
    if config is None and not names and (Path.cwd() / families.CONFIG_NAME).is_file():
        config = Path(families.CONFIG_NAME)
    if config is not None and not names:
        if not config.is_file():
            raise UsageError(f"--config {config}: no such file")
        names, configured = families.read_config(config)
        out = out if out is not None else configured
        args.output_names = families.read_names(config)
    if not names:
        return None, out
    if out is None and out_required:
        raise UsageError("--family given without --out (or an 'out' in slamjac.toml): say where "
                         "the kernels go")
    return families.load_all(names), out


def _generate_or_check(args, progress) -> int:
    from . import families
    modules, out = _user_families(args)
    if modules is not None and getattr(args, "only", None):
        raise UsageError("--only selects among the project's families; with --family, name only "
                         "the files you want")
    from . import pipeline               # SymPy, Jinja2, every family
    with families.use(modules, *args.output_names) if modules is not None else contextlib.nullcontext():
        if args.command == "generate":
            out = out if out is not None else default_output()
            start = time.perf_counter()
            files = pipeline.generate(out, args.only, progress, args.jobs, use_cache=not args.no_cache)
            if progress:
                progress.say(f"wrote {len(files)} files to {out} in {time.perf_counter() - start:.1f} s")
            return 0
        out = out if out is not None else default_output()
        stale = pipeline.check(out, jobs=args.jobs, use_cache=not args.no_cache)
    if stale:
        print(f"slamjac check: {len(stale)} file(s) out of date in {out} "
              f"(run 'slamjac generate'):")
        for name in stale:
            print(f"  {name}")
        return 1
    print(f"slamjac check: {out} is up to date")
    return 0


def _pipeline_error(exc: BaseException) -> str | None:
    """The one line for an error of the pipeline the user can fix, or None. Looked up only
    once an exception arrives, so that `list` and `audit` never import the pipeline."""
    if "jinja2" in sys.modules and isinstance(exc, sys.modules["jinja2"].TemplateError):
        return f"slamjac: error: template {_template_location(exc)}: {exc.message}"
    from .output import PipelineError
    from .kernel import SpecError
    if isinstance(exc, (PipelineError, SpecError)):
        return f"slamjac: error: {exc}"
    return None


def main(argv=None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:              # bare `slamjac`: what it can do
        parser.print_help()
        return 0
    progress = None if getattr(args, "quiet", False) else Progress()
    try:
        return _run(args, progress)
    except UsageError as exc:
        print(f"slamjac: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:              # e.g. `slamjac list | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        if isinstance(progress, Progress):
            progress._end_line()
        print("slamjac: interrupted; the output folder was left as it was" if args.command == "generate"
              else "slamjac: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        line = _pipeline_error(exc)
        if line is None:
            raise
        if isinstance(progress, Progress):
            progress._end_line()
        print(line, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
