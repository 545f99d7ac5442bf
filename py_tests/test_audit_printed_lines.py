"""Every printed line of every multi-line numbered equation of the notes is transcribed.

The number of printed lines of an equation is read from the notes' text itself
(/work/shared/notes's copy, the one derive/notes/ transcribes; the test is skipped without
it): the rows of its display, split at the ``\\\\`` outside any matrix or brace, with two
rules of the notes' layout — a row that begins with ``\\quad`` continues the row before it
(eq 162's matrix of increments, its "+ …" second half), and a numbered display whose first
row begins with ``=`` continues the unnumbered display just before it (eq 162's first line).
The counts are kept in PRINTED (CI has no copy of the notes): where the notes are
present, the table must be what they print. The number transcribed is that of distinct
printed lines over the equation's formulas (HandFormula.steps and the final line; eq
175[0,0] and the like count as eq 175). No audit runs: this reads the transcriptions only.

Run: pytest py_tests/test_audit_printed_lines.py
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from derive.notes import all_formulas

NOTES = Path(os.environ.get("SLAMJAC_NOTES", "/work/shared/notes/slam-errors-and-jacobians.txt"))
_ENV = re.compile(r"\\(begin|end)\{(\w+\*?)\}")
_ALIGN = {"aligned", "align", "align*", "split", "gathered"}
_NUMBER = re.compile(r"\\quad\s*\((\d+)\)|\\tag\{(\d+)\}")

# {equation: printed lines} of every numbered equation printing more than one line, as
# printed_lines() reads the notes (test_the_table_is_what_the_notes_print keeps it so).
PRINTED = {
    "19": 2, "24": 2, "26": 2, "33": 3, "35": 4, "38": 3, "40": 2, "42": 2, "43": 4, "44": 3,
    "45": 2, "46": 3, "47": 2, "48": 4, "50": 3, "52": 2, "53": 2, "54": 7, "57": 6, "61": 3,
    "62": 2, "67": 2, "68": 2, "70": 4, "73": 2, "75": 2, "77": 2, "78": 2, "79": 4, "80": 2,
    "85": 2, "86": 5, "89": 2, "90": 2, "92": 5, "94": 2, "96": 3, "99": 3, "102": 3, "104": 2,
    "106": 2, "107": 3, "108": 2, "111": 5, "115": 3, "120": 4, "121": 2, "122": 2, "123": 4,
    "124": 3, "125": 2, "134": 3, "137": 3, "140": 3, "142": 2, "144": 2, "151": 3, "153": 3,
    "154": 4, "158": 4, "162": 3, "163": 4, "165": 2, "167": 10, "168": 10, "169": 4, "170": 2,
    "173": 2, "183": 8, "184": 3, "185": 2, "186": 2, "188": 3, "189": 2, "190": 7, "191": 4,
    "193": 7, "195": 8, "196": 3, "197": 3, "198": 2, "199": 3, "200": 3, "201": 3
}
# Equations whose transcription holds fewer distinct lines than printed, each with its
# reason (reviewed): none today. An entry must name the lines left out and why.
NOT_EVERY_LINE: dict[str, tuple[int, str]] = {}


def rows(body: str) -> list[str]:
    """The display's rows: split at ``\\\\`` outside a matrix environment and outside braces."""
    out, start, env, brace, i = [], 0, 0, 0, 0
    while i < len(body):
        m = _ENV.match(body, i)
        if m:
            if m.group(2) not in _ALIGN:
                env += 1 if m.group(1) == "begin" else -1
            i = m.end()
            continue
        if body.startswith("\\\\", i):
            if env == 0 and brace == 0:
                out.append(body[start:i])
                start = i + 2
            i += 2
            continue
        if body.startswith("\\{", i) or body.startswith("\\}", i):
            i += 2
            continue
        brace += {"{": 1, "}": -1}.get(body[i], 0)
        i += 1
    out.append(body[start:])
    return out


def _strip(row: str) -> str:
    return re.sub(r"^(\s|&|\\begin\{aligned\})+", "", row)


def printed_lines(text: str) -> dict[str, int]:
    """{equation number: printed lines} for every display with exactly one number."""
    counts: dict[str, int] = {}
    previous = None                          # the last unnumbered display's line count
    for m in re.finditer(r"\$\$(.*?)\$\$", text, re.S):
        body = m.group(1)
        numbers = [a or b for a, b in _NUMBER.findall(body)]
        lines = [r for r in rows(body) if not _strip(r).startswith("\\quad")]
        n = len(lines)
        if not numbers:
            previous = n
            continue
        if len(numbers) == 1:
            if _strip(lines[0]).startswith("=") and previous is not None:
                n += previous
            counts[numbers[0]] = counts.get(numbers[0], 0) + n
        previous = None
    return counts


def transcribed_lines() -> dict[str, int]:
    lines: dict[str, set[int]] = {}
    for f in all_formulas():
        number = re.match(r"\d+", f.equation)
        if number:
            lines.setdefault(number.group(0), set()).update([s.line for s in f.steps] + [f.final_line])
    return {eq: len(v) for eq, v in lines.items()}


def test_the_counting_reads_the_layouts_it_must():
    # rows inside a matrix do not count; \quad rows continue; "=" continues the display before
    text = ("$$a = b$$ $$\\begin{aligned} &= \\begin{bmatrix} 1 \\\\ 2 \\end{bmatrix} \\\\ &\\quad + c \\\\ "
            "&= d \\end{aligned} \\quad (7)$$ $$x \\\\ y \\tag{8}$$")
    assert printed_lines(text) == {"7": 3, "8": 2}


def test_the_table_is_what_the_notes_print():
    if not NOTES.is_file():
        pytest.skip(f"the notes' text is not at {NOTES} (set SLAMJAC_NOTES)")
    counts = printed_lines(NOTES.read_text(encoding="utf-8"))
    assert {eq: n for eq, n in counts.items() if n > 1} == PRINTED


def test_every_printed_line_of_a_multi_line_equation_is_transcribed():
    transcribed = transcribed_lines()
    wrong = [f"eq {eq}: {n} printed lines, {transcribed.get(eq, 0)} transcribed"
             for eq, n in PRINTED.items() if transcribed.get(eq, 0) != NOT_EVERY_LINE.get(eq, (n,))[0]]
    assert not wrong, "; ".join(wrong)
