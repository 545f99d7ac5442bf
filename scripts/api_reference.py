"""Write docs/api.md, the reference of the authoring API (`from slamjac import …`), from
the docstrings of derive/api.py's exports and of the modules lie and camera.

    python scripts/api_reference.py          # rewrite docs/api.md
    python scripts/api_reference.py --check  # exit 1 if docs/api.md is out of date

py_tests/test_api.py runs the check and imports every name the page lists.
"""

from __future__ import annotations

import inspect
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

PAGE = REPO / "docs" / "api.md"

INTRO = """\
# The authoring API

Everything a kernel definition needs is importable from the package root:

```python
from slamjac import KernelSpec, Input, JacobianSpec, let, SE3_LEFT, euclidean, lie, camera
```

The project's own families (derive/errors/) are written against exactly these names
(`from .. import …`); anything not listed here is internal and may change. Importing
`slamjac` alone is cheap: the API (and SymPy) is loaded on first use of one of these
names. docs/first-error-term.md walks through a first kernel; docs/adding-a-family.md
describes a family file (FAMILY, KERNELS, optional SECTION and references); a family
file may also ship HAND_FORMULAS, which `slamjac audit` judges (docs/first-error-term.md).

This page is written by `python scripts/api_reference.py` from the docstrings (the test
suite checks it is up to date and that every name below imports from `slamjac`).
"""

SECTIONS = (
    ("Defining a kernel", ["KernelSpec", "Input", "JacobianSpec", "KINDS", "SpecError"]),
    ("Inside a residual function", ["let", "let_element", "let_log", "group_element",
                                    "GroupElement", "adopt", "derive", "sampled_function",
                                    "SampledFunction", "series_function", "SeriesFunction",
                                    "series_derivative"]),
    ("Retractions (how a Jacobian's perturbation is applied)",
     ["Retraction", "euclidean", "euclidean_stack", "SO3_LEFT", "SO3_RIGHT", "SO3xR3_LEFT",
      "SE3_LEFT", "SE3_RIGHT", "QUAT_LEFT", "QUAT_RIGHT", "QUAT_RIGHT_SMALL_ANGLE",
      "QUAT_VECTOR_ADDITIVE", "R3_QUAT_RIGHT", "R3_QUAT_RIGHT_SMALL_ANGLE", "LINE_ORTHONORMAL"]),
    ("Auditing your hand formulas (`slamjac audit --family FILE`)", ["HandFormulaSpec"]),
)


def _signature(name: str, obj) -> str:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return name
    params = []
    for p in sig.parameters.values():
        text = p.name if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) else (
            ("*" if p.kind == p.VAR_POSITIONAL else "**") + p.name)
        if p.default is not p.empty:   # a function default by its name (no address)
            text += "=" + (p.default.__name__ if callable(p.default) else repr(p.default))
        params.append(text)
    return f"{name}({', '.join(params)})"


def _entry(title: str, obj) -> list[str]:
    from derive.retractions import Retraction
    if isinstance(obj, Retraction):
        return [f"### `{title}`", "",
                f"Retraction `{obj.name}`: δ ∈ R^{obj.dim} applied to {obj.arity} input"
                f"{'s' if obj.arity > 1 else ''}: {obj.update}.", ""]
    if isinstance(obj, tuple):
        return [f"### `{title}`", "", "The input kinds: " + ", ".join(f'"{k}"' for k in obj)
                + " (see Input).", ""]
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        head = title
    elif callable(obj) and not isinstance(obj, type(inspect)):
        head = _signature(title, getattr(obj, "__wrapped__", obj))
    else:
        head = title
    doc = inspect.getdoc(obj) or ""
    if type(obj).__name__ == "LieGroup":
        doc = "SE(3) as pairs (R, t), tangent ξ = [ω; v]: the group for group_element and let_log."
    return [f"### `{head}`", "", doc, ""]


def render() -> str:
    import derive
    from derive import api, camera, lie
    lines = [INTRO]
    for title, names in SECTIONS:
        lines += [f"## {title}", ""]
        for name in names:
            lines += _entry(name, getattr(api, name))
    for module, blurb in ((lie, "SO(3), SE(3) and unit quaternions ([w, x, y, z], Hamilton)"),
                          (camera, "the pinhole camera chain and the equidistant (fisheye) model")):
        short = module.__name__.split(".")[-1]
        lines += [f"## `{short}`: {blurb}", "", inspect.getdoc(module).split("\n\n")[0], ""]
        for name in module.__all__:
            lines += _entry(f"{short}.{name}", getattr(module, name))
    assert set(derive.__all__) == set(api.__all__)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str]) -> int:
    text = render()
    if "--check" in argv:
        if not PAGE.is_file() or PAGE.read_text(encoding="utf-8") != text:
            print(f"{PAGE} is out of date: run python scripts/api_reference.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
