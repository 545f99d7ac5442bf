"""Chart of instructions per call per kernel: generated vs hand-written vs Ceres autodiff.

Run by bench/run.py in bench/.venv (matplotlib):  chart.py results.json out.png
Bars: callgrind `Ir` of the not-inlined kernel function, double builds; log scale, because
autodiff is one to two orders of magnitude above the other two.
"""

import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(results_path: str, out_path: str) -> int:
    results = json.load(open(results_path))
    cases = [c for c in results["cases"] if c["scalar"] == "double"]
    kernels = []
    for c in cases:
        if c["kind"] == "generated" and c["kernel"] not in kernels:
            kernels.append(c["kernel"])

    def ir(kernel, kind):
        for c in cases:
            if c["kernel"] == kernel and c["kind"] == kind:
                return c.get("noinline", {}).get("kernel")
        return None

    kinds = [("generated", "slamjac generated", "#1f77b4"), ("hand", "hand-written", "#ff7f0e"),
             ("autodiff", "Ceres autodiff", "#7f7f7f")]
    width = 0.27
    fig, ax = plt.subplots(figsize=(max(8, 1.1 * len(kernels) + 2), 5.5))
    for k, (kind, label, color) in enumerate(kinds):
        xs, ys = [], []
        for i, name in enumerate(kernels):
            v = ir(name, kind)
            if v:
                xs.append(i + (k - 1) * width)
                ys.append(v)
        bars = ax.bar(xs, ys, width, label=label, color=color)
        for b, v in zip(bars, ys):
            ax.annotate(f"{v:.0f}", (b.get_x() + b.get_width() / 2, v), ha="center", va="bottom",
                        fontsize=7, rotation=90, xytext=(0, 2), textcoords="offset points")
    ax.set_yscale("log")
    top = max((ir(n, k) or 0) for n in kernels for k, _, _ in kinds)
    ax.set_ylim(bottom=50, top=top * 4)
    ax.set_xticks(range(len(kernels)))
    ax.set_xticklabels(kernels, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("instructions per call (callgrind Ir, log scale)")
    ax.set_title("Residual + all Jacobians, double, kernel not inlined "
                 f"({results['machine'].get('compiler', '')}, {results['machine'].get('flags', '')})",
                 fontsize=8)
    ax.legend(fontsize=8)
    ax.grid(axis="y", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:3]))
