"""audit.json as the text table `slamjac audit` prints. Imports neither SymPy nor the
notes, so that printing the committed audit takes a fraction of a second."""

from __future__ import annotations

import re
from typing import Mapping

VERDICTS = ("correct", "typo", "dimension", "convention", "inconsistent", "unverifiable")


def first_sentence(text: str) -> str:
    match = re.search(r"(?<=[.])\s+(?=[A-Z])", text)
    return text[: match.start()] if match else text


def render_table(report: Mapping) -> str:
    """Plain-text table for `slamjac audit`."""
    header = ("id", "eq", "quantity", "verdict", "explanation")
    rows = [(f["id"], f["equation"], f["quantity"], f["verdict"], first_sentence(f["explanation"]))
            for f in report["findings"]]
    widths = [max(len(r[k]) for r in [header, *rows]) for k in range(4)]
    lines = []
    for r in [header, *rows]:
        lines.append("  ".join(r[k].ljust(widths[k]) for k in range(4)) + "  " + r[4])
    lines.insert(1, "  ".join("-" * w for w in widths) + "  " + "-" * len(header[4]))
    counts = {v: sum(f["verdict"] == v for f in report["findings"]) for v in VERDICTS}
    lines.append("")
    lines.append(", ".join(f"{n} {v}" for v, n in counts.items() if n))
    return "\n".join(lines) + "\n"
