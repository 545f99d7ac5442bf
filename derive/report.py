"""audit.json as the text `slamjac audit` prints (the table of findings, or with --wrong
the errata), and the pieces AUDIT.md shares with it. Imports neither SymPy nor the notes,
so that printing the committed audit takes a fraction of a second."""

from __future__ import annotations

import re
from typing import Mapping

VERDICTS = ("correct", "typo", "dimension", "convention", "inconsistent", "unverifiable")

# What each verdict means, and whether it is an error in the notes (AUDIT.md's legend).
LEGEND = (
    ("typo", "error in the notes",
     "some entries of a printed line differ under every reading; those of the closest reading are listed"),
    ("inconsistent", "error in the notes",
     "a definition (or a line) contradicts another statement of the notes, e.g. its nomenclature"),
    ("dimension", "error in the notes",
     "a stated or printed shape differs from the derived one, or a line cannot be formed as printed "
     "(the values may still be right: read the explanation)"),
    ("convention", "a convention the reader must know",
     "wrong as stated, exactly right under another sign, ordering or perturbation (named in the "
     "explanation); use it only with that convention"),
    ("unverifiable", "not decided",
     "a symbol has no meaning in the notes, or the numeric and symbolic checks disagree or are "
     "both inconclusive"),
    ("correct", "right as printed", "every printed line equals what it claims, under the notes' own reading"),
)

WIDTH = 160                # the longest line `slamjac audit` prints
REFERENCE_WIDTH = 24       # of a hand formula's references in the table's eq column
_CUT = " … (full text: slamjac audit --json)"


def first_sentence(text: str) -> str:
    match = re.search(r"(?<=[.])\s+(?=[A-Z])", text)
    return text[: match.start()] if match else text


def cut(text: str, width: int, pointer: str = " …") -> str:
    """text in at most `width` characters, ending in `pointer` when cut."""
    text = text.replace("\n", " ")
    return text if len(text) <= width else text[: max(0, width - len(pointer))].rstrip() + pointer


def wrong_lines(f: Mapping) -> str:
    """A finding's non-correct printed lines (for an error, those in error), the final one
    with its wrong entries."""
    parts = []
    error = f["verdict"] in ("typo", "inconsistent", "dimension")
    for line in f.get("lines", []):
        if line["verdict"] == "correct" or (error and line["verdict"] == "convention"):
            continue
        text = f"line {line['index']}"
        if line.get("final") and f.get("entries"):
            idx = [f"[{e['index'][0]},{e['index'][1]}]" for e in f["entries"]]
            text += " " + " ".join(idx[:6]) + (f" +{len(idx) - 6}" if len(idx) > 6 else "")
        parts.append(text)
    return ", ".join(parts)


def errata(report: Mapping) -> list[tuple[str, str, str, str, str, str]]:
    """(id, equation, section, verdict, wrong lines/entries, fix): one per non-correct finding,
    in the notes' order."""
    return [(f["id"], f.get("equation", ""), f.get("section", ""), f["verdict"], wrong_lines(f),
             f.get("fix") or first_sentence(f["explanation"]))
            for f in report["findings"] if f["verdict"] != "correct"]


def _columns(rows, widths, width: int) -> list[str]:
    out = []
    for r in rows:
        line = "  ".join(r[k].ljust(widths[k]) for k in range(len(widths))) + "  " + r[-1]
        out.append(cut(line.rstrip(), width, _CUT if len(r[-1]) > 20 else " …"))
    return out


def render_table(report: Mapping, width: int = WIDTH) -> str:
    """Plain-text table for `slamjac audit`: one line per finding, at most `width` characters
    (a longer explanation is cut, pointing to the JSON). The eq column holds the notes'
    equation, or for a user's hand formula the start of its `references`."""
    header = ("id", "eq", "quantity", "verdict", "explanation")
    # a user's hand formula (derive/hand.py) cites its references where the notes' cite an equation
    rows = [(f["id"], f["equation"] or cut(f.get("references", ""), REFERENCE_WIDTH), f["quantity"],
             f["verdict"], first_sentence(f["explanation"])) for f in report["findings"]]
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(4)]
    lines = _columns([header], widths, width)
    lines.append("  ".join("-" * w for w in widths) + "  " + "-" * len(header[4]))
    lines += _columns(rows, widths, width)
    counts = {v: sum(f["verdict"] == v for f in report["findings"]) for v in VERDICTS}
    lines.append("")
    lines.append(", ".join(f"{n} {v}" for v, n in counts.items() if n))
    return "\n".join(lines) + "\n"


def render_errata(report: Mapping, width: int = WIDTH) -> str:
    """Plain-text errata for `slamjac audit --wrong`: per finding that is not correct, a
    line with its id, section, verdict and wrong lines/entries, and an indented line with
    the fix; then the prose misstatements. At most `width` characters a line."""
    header = ("id", "§", "verdict", "wrong lines / entries")
    rows = [(fid, section, verdict, wrong, fix) for fid, _, section, verdict, wrong, fix in errata(report)]
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(3)]
    lines = _columns([header], widths, width)
    lines.append("  ".join("-" * w for w in widths) + "  " + "-" * len(header[3]))
    for r in rows:
        lines += _columns([r[:4]], widths, width)
        lines.append(cut(f"    fix: {r[4]}", width, _CUT))
    prose = report.get("prose", [])
    if prose:
        lines += ["", "prose (misstatements outside the numbered equations):"]
        for p in prose:
            lines.append(cut(f"{p['id']}  §{p['section']}", width, _CUT))
            lines.append(cut(f"    fix: {p['fix']}", width, _CUT))
    lines.append("")
    lines.append(f"{len(rows)} of {len(report['findings'])} findings are not correct; "
                 "the full findings: slamjac audit --json")
    return "\n".join(lines) + "\n"
