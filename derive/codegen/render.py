"""Intermediate form → C++ and Python source text (through the Jinja2 templates).

body.py turns the IR's nested blocks into statement lines for each language; this module
gives the templates those lines and each kernel's context (names, types, conventions);
the templates own everything around them (doc comments, signatures, includes, layout).
"""

from __future__ import annotations

import functools
import os
import re
from pathlib import Path

import jinja2

from ..kernel import SpecError
from .body import _cpp_type, _entries, _is_zero, _value_shape, cpp_argument, cpp_body, python_body
from .ir import KernelIR
from .printers import break_lines, reflow

# The templates: slamjac/templates/ inside an installed package (package data, see
# pyproject.toml), else templates/ at the root of the source tree this file belongs to.
_PACKAGE = Path(__file__).resolve().parents[1]
TEMPLATE_DIR = next((d for d in (_PACKAGE / "templates", _PACKAGE.parent / "templates") if d.is_dir()),
                    _PACKAGE.parent / "templates")
# What every run reads (a family's EXTRA_TEMPLATES come on top); pipeline.check_templates
# looks for them before any derivation.
CORE_TEMPLATES = ("cpp/kernel.h.j2", "cpp/kernel_doc.h.j2", "cpp/kernel_function.h.j2",
                  "cpp/kernel_section.h.j2", "cpp/linearization.h.j2", "cpp/umbrella.h.j2",
                  "python/family.py.j2", "python/__init__.py.j2")


# What every kernel does with non-finite inputs (py_tests/test_hardening_bad_input.py
# feeds each input entry NaN, +Inf and −Inf, in NumPy and in C++ under the sanitizers).
NON_FINITE = ("a NaN in an input entry makes NaN every output entry that depends on it; "
              "±Inf gives unspecified, possibly non-finite values. No input raises, traps or "
              "is undefined behaviour.")


ROTATION_DRIFT = (" A rotation input slightly off orthonormal (an estimator's drift) is not "
                  "renormalised and gives finite values.")


def template_dir() -> Path:
    """The folder SLAMJAC_TEMPLATES names (to try out an edited template set without
    touching the repository), else the installed package's templates or the source tree's
    templates/ (TEMPLATE_DIR)."""
    return Path(os.environ.get("SLAMJAC_TEMPLATES") or TEMPLATE_DIR)

def template_environment() -> jinja2.Environment:
    """The Jinja2 environment of the templates in template_dir(), for the kernels' C++
    namespace (families.names()). One per (folder, namespace) in a process, so each
    template is compiled once, not once per file rendered; it re-reads a template
    whose file changed (Jinja2's auto_reload)."""
    return _environment(str(template_dir()), _names()[0])


@functools.lru_cache(maxsize=8)
def _environment(folder: str, namespace: str) -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(folder),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["code"] = _code_filter
    env.filters["reflow"] = _reflow_filter
    env.filters["wrap"] = wrap
    env.globals["cpp_namespace"] = namespace      # the kernels' C++ namespace
    return env


def _names() -> tuple[str, str]:
    from ..families import names
    return names()


def _code_filter(text: str, lang: str) -> str:
    """Block filter: each line of `text` (one whole statement or comment a line) laid
    out within WIDTH columns by printers.break_line."""
    return "\n".join(break_lines(text.split("\n"), lang))


def _reflow_filter(text: str, extra: int = 2, marker: str = "") -> str:
    """Block filter: each line of prose in `text` wrapped within WIDTH columns."""
    return "\n".join(piece for line in text.split("\n") for piece in reflow(line, extra, marker))


def kernel_context(ir: KernelIR) -> dict:
    spec = ir.spec
    jac_by_input = {}
    for o in ir.outputs:
        for w in o.wrt:
            jac_by_input.setdefault(w, []).append(f"{o.retraction} ({o.name})")
    for j in getattr(getattr(spec, "of", None), "jacobians", ()):   # a linearization's kernel
        for w in j.wrt:
            jac_by_input.setdefault(w, []).append(f"{j.retraction.name} ({j.name})")
    inputs = []
    for inp in spec.inputs:
        retractions = sorted(set(jac_by_input.get(inp.name, [])))
        inputs.append({
            "name": inp.name, "kind": inp.kind, "shape": list(inp.shape), "doc": inp.doc,
            "cpp_type": _cpp_type(inp.shape, inp.kind),
            "cpp": cpp_argument(inp.name, inp.kind, inp.shape),
            "py_shape": "(..., " + ", ".join(str(s) for s in inp.shape) + ")" if inp.shape else "(...)",
            "retraction": ", ".join(retractions) if retractions else "none (not differentiated)",
        })
    outputs = []
    output_kinds = dict(spec.output_kinds)
    for o in ir.outputs:
        shape = _value_shape(o)
        outputs.append({
            "name": o.name, "main": o.is_residual, "role": o.role, "shape": list(shape),
            "kind": output_kinds.get(o.name, "array"), "doc": o.doc,
            "cpp_type": _cpp_type(shape, output_kinds.get(o.name, "vector")),
            "py_shape": "(..., " + ", ".join(str(s) for s in shape) + ")",
            "wrt": list(o.wrt), "retraction": o.retraction,
            "tangent_update": o.tangent_update if spec.section else without_notes(o.tangent_update),
            "has_zeros": any(_is_zero(e) for _, e in _entries(o)),
        })
    return {
        "family": spec.family, "cpp_name": spec.name, "python_name": spec.python_name,
        "summary": spec.summary, "conventions": spec.conventions, "section": spec.section,
        "equations": list(spec.equations), "preconditions": spec.preconditions,
        "cpp_citation": citation(spec, "cpp"), "py_citation": citation(spec, "python"),
        "non_finite": NON_FINITE + (ROTATION_DRIFT if any(i.kind == "rotation" for i in spec.inputs) else ""),
        "op_count": ir.op_count, "inputs": inputs, "outputs": outputs,
        "residual": next(o for o in outputs if o["main"]),
        # the input whose Eigen type gives Scalar when the call does not name it
        "scalar_from": next((i["cpp"]["template"] for i in inputs if i["cpp"]["template"]), None),
        "needs_geometry": any(inp.kind == "quaternion" for inp in spec.inputs) or bool(output_kinds),
        "value_outputs": [o for o in outputs if o["role"] == "value" and not o["main"]],
        "jacobians": [o for o in outputs if o["role"] == "jacobian"],
        "optional": [o for o in outputs if not o["main"]],
        # a kernel's fused linearizations share one header (render_cpp_linearizations)
        "cpp_header": f"slamjac/{spec.family}/{spec.of.python_name}_linearization.h"
                      if getattr(spec, "of", None) is not None else f"slamjac/{spec.family}/{spec.python_name}.h",
        "python_module": f"{_names()[1]}.{spec.family}",
        "cpp_namespace": _names()[0],
        # a fused linearization kernel (derive/linearization.py): many long output names
        "linearization": getattr(spec, "of", None) is not None,
    }


def citation(spec, lang: str) -> str:
    """Where a kernel's formula comes from, as its generated docs say it right after the
    summary (C++, "; notes §3.1, eqs (33), (43)") or before the op count (Python, "Notes
    §3.1, eqs 33, 43. ", or "References: ….\n    "): the notes' section and equations when it has a section, else its
    `references` text, else nothing (a kernel from outside the notes cites no notes)."""
    if spec.section:
        if lang == "cpp":
            eqs = ", ".join(f"({e})" for e in spec.equations)
            return f"; notes §{spec.section}" + (f", eqs {eqs}" if eqs else "")
        eqs = ", ".join(spec.equations)
        return f"Notes §{spec.section}" + (f", eqs {eqs}" if eqs else "") + ". "
    if spec.references:
        text = spec.references.strip().rstrip(".")
        # Python: a line of its own (the docstring's next line starts "Op count")
        return f"; references: {text}" if lang == "cpp" else f"References: {text}.\n    "
    return ""


def without_notes(text: str) -> str:
    """A retraction's update text without its citations of the notes (" (notes eq 77)",
    ", notes eq 43", "the notes' small-angle δq, eq 172"), for a kernel that is not in the
    notes: its docs cite nothing it does not come from."""
    text = re.sub(r"\s*\(notes eqs? [0-9][0-9, ]*\)", "", text)
    text = re.sub(r",\s*notes eqs? [0-9][0-9, ]*(?=\))", "", text)
    return re.sub(r"the notes' ([^,()]*), eqs? [0-9]+", r"the \1", text)


def wrap(text: str, width: int = 88, prefix: str = "") -> list[str]:
    import textwrap
    return textwrap.wrap(text, width=width - len(prefix), break_on_hyphens=False) or [""]


def render_cpp_header(ir: KernelIR) -> str:
    env = template_environment()
    body = cpp_body(ir)
    ctx = kernel_context(ir)
    if ctx["scalar_from"] is None:
        raise SpecError(f"kernel {ir.spec.name}: a C++ kernel needs a matrix, vector or quaternion "
                        f"input (its Scalar is deduced from one)")
    return env.get_template("cpp/kernel.h.j2").render(k=ctx, body=body.lines, functions=body.functions,
                                                      inputs_read=body.inputs_read)


def render_cpp_linearizations(irs: list[KernelIR]) -> str:
    """The one C++ header of a kernel's fused linearizations (derive/linearization.py):
    every weight form its spec asks for, each function documented as a kernel's header
    documents it. `irs` are those linearizations' IRs, all of one kernel, in order."""
    env = template_environment()
    sections, contexts = [], []
    for ir in irs:
        body = cpp_body(ir)
        ctx = kernel_context(ir)
        contexts.append(ctx)
        sections.append(env.get_template("cpp/kernel_section.h.j2").render(
            k=ctx, body=body.lines, functions=body.functions, inputs_read=body.inputs_read))
    return env.get_template("cpp/linearization.h.j2").render(
        of=irs[0].spec.of.name, names=[c["cpp_name"] for c in contexts], sections=sections,
        needs_geometry=any(c["needs_geometry"] for c in contexts))


def render_python_module(family: str, irs: list[KernelIR], summary: str) -> str:
    env = template_environment()
    kernels = []
    for ir in irs:
        ctx = kernel_context(ir)
        ctx["body"] = python_body(ir).lines
        kernels.append(ctx)
    return env.get_template("python/family.py.j2").render(family=family, summary=summary, kernels=kernels)


def render_umbrella(headers: list[str]) -> str:
    return template_environment().get_template("cpp/umbrella.h.j2").render(headers=headers)


def render_python_init(families: list[str]) -> str:
    return template_environment().get_template("python/__init__.py.j2").render(families=families)


def render_extra(template: str) -> str:
    """A family's hand-written helper (EXTRA_TEMPLATES), emitted with its kernels."""
    return template_environment().get_template(template).render()
