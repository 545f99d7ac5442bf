"""Per-pass savings of the IR's pass list over every kernel, as a markdown table.

    python bench/ir_passes.py [-j N] [--only FAMILY ...] [--out FILE]

Each kernel is compiled the way the generator does (derive/strategy.py's choice); its
KernelIR.pass_log records the cost (ops, printed ops) before and after every pass run.
A pass's saving on a kernel is its drop in ops where its result was kept (the acceptance
rule of derive/codegen/ir/cost.py), measured in list order: what it saves after the passes
before it. The table sums that over all kernels; % is of the kernels' total op count.
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _family(name):
    from derive import pipeline
    rows = []
    for ir in pipeline.build_family(name).irs:
        rows.append((ir.spec.name, ir.op_count,
                     [(r.name, r.before[0] - r.after[0], r.kept, r.before[1] - r.after[1])
                      for r in ir.pass_log],
                     ir.pass_log[0].before[0] if ir.pass_log else ir.op_count))
    return rows


def table(rows) -> str:
    from derive.codegen.ir import PASSES
    total = sum(ops for _, ops, _, _ in rows)
    lowered = sum(ops for _, _, _, ops in rows)
    lines = ["# IR passes: ops saved per pass", "",
             "`python bench/ir_passes.py -j 2 --out bench/IR_PASSES.md` (each pass in list order, after",
             "the passes before it; see the script's docstring).", "",
             f"{len(rows)} kernels: {lowered} ops after lowering (CSE), {total} after the passes.",
             "", "| pass | kernels where kept | ops saved | % of total ops | printed ops saved |",
             "| --- | ---: | ---: | ---: | ---: |"]
    for p in PASSES:
        kept_rows = [(d, dp) for _, _, log, _ in rows for n, d, kept, dp in log
                     if n == p.name and kept]
        saved = sum(d for d, _ in kept_rows)
        lines.append(f"| {p.name} | {len(kept_rows)} | {saved} | {100 * saved / total:.2f}% "
                     f"| {sum(dp for _, dp in kept_rows)} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from derive import pipeline
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("-j", "--jobs", type=int, default=1)
    ap.add_argument("--only", nargs="*", help="families (default: all)")
    ap.add_argument("--out", type=Path, help="also write the table to this file")
    args = ap.parse_args(argv)
    names = pipeline.select_families(args.only)
    if args.jobs > 1:
        with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
            per_family = pool.map(_family, names)
    else:
        per_family = [_family(n) for n in names]
    rows = [r for fam in per_family for r in fam]
    text = table(rows)
    print(text, end="")
    if args.out:
        args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
