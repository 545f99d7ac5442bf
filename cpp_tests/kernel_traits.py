#!/usr/bin/env python3
"""Write the kernel traits headers: for every kernel of generated/kernels.json, what a C++ test
descriptor (kernel_harness.h) would otherwise repeat by hand — its name, its inputs' and
Jacobians' names and Eigen types, and the call — so a family's C++ test writes only what
kernels.json cannot say: the perturbation, the sampler and the independent residual.

For kernel K, ``slamjac_test::traits::K`` has:

    static constexpr const char* kName;                        // "K"
    static constexpr std::array<const char*, n> kInputNames;   // kernels.json order
    static constexpr std::array<const char*, m> kJacobianNames;
    template <typename S> using Inputs = std::tuple<...>;      // S, Eigen::Matrix<S, r, c>,
                                                               // Eigen::Quaternion<S>
    template <typename S> using Jacobians = std::tuple<Eigen::Matrix<S, r, c>...>;
    template <typename S, typename... P>
    static auto Call(const Inputs<S>&, P... jacobian_pointers); // slamjac::K<S>(inputs..., P...)

A kernel whose optional outputs are not all Jacobians (a map's second value) gets no
Call: its test writes its own.

A kernel with fused linearizations (kernels.json "linearizations", docs/linearization.md)
also has, for kernel_harness.h's CheckLinearizations (m residual rows, n = Σ Jacobian
columns):

    static constexpr int kResidualRows = m, kTangentSize = n;
    static constexpr std::array<const char*, f> kLinearizationForms;  // "none", "scalar", …
    static constexpr std::array<const char*, b> kBlockNames;  // "cost", "H_a_b"…, "g_a"…
    template <typename S> using Blocks = std::tuple<Eigen::Matrix<S, 1, 1>, H…, g…>;
    template <typename S>
    static Eigen::Matrix<S, m, 1> Linearize(std::size_t form, const Inputs<S>&, S w,
                                            const Eigen::Matrix<S, m, m>& W, Blocks<S>*);
        // the linearization of weight form kLinearizationForms[form] (w or W its weight)
    template <typename S>
    static void Assemble(const Blocks<S>&, Eigen::Matrix<double, n, n>* H,
                         Eigen::Matrix<double, n, 1>* g);   // H (both triangles) and g
    template <typename S>
    static bool DiagonalBlocksSymmetric(const Blocks<S>&);   // each H_a_a == its transpose

One header per family, OUT_DIR/kernel_traits/<family>.h, including only that family's
kernel headers (a test includes "kernel_traits/<family>.h").

Usage: python3 cpp_tests/kernel_traits.py generated/kernels.json OUT_DIR
           writes OUT_DIR/kernel_traits/<family>.h (a file only when its text changed)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _eigen(kind: str, shape) -> str:
    if kind == "quaternion":
        return "Eigen::Quaternion<S>"
    if len(shape) == 0:
        return "S"
    if len(shape) == 1:
        return f"Eigen::Matrix<S, {shape[0]}, 1>"
    return f"Eigen::Matrix<S, {shape[0]}, {shape[1]}>"


def _names(names) -> str:
    return ", ".join(f'"{n}"' for n in names)


def kernel_traits(k) -> str:
    jacobians = [o for o in k["outputs"] if o["role"] == "jacobian"]
    optional = [o for o in k["outputs"] if not o["main"]]
    inputs = ", ".join(_eigen(i["kind"], i["shape"]) for i in k["inputs"])
    lines = [f"struct {k['name']} {{",
             f"  static constexpr const char* kName = \"{k['name']}\";",
             f"  static constexpr std::array<const char*, {len(k['inputs'])}> kInputNames = {{"
             f"{_names(i['name'] for i in k['inputs'])}}};",
             f"  static constexpr std::array<const char*, {len(jacobians)}> kJacobianNames = {{"
             f"{_names(o['name'] for o in jacobians)}}};",
             "  template <typename S>",
             f"  using Inputs = std::tuple<{inputs}>;",
             "  template <typename S>",
             f"  using Jacobians = std::tuple<{', '.join(_eigen('array', o['shape']) for o in jacobians)}>;"]
    if optional == jacobians:
        lines += ["  template <typename S, typename... P>",
                  "  static auto Call(const Inputs<S>& x, P... jacobians) {",
                  "    return std::apply(",
                  f"        [&](const auto&... a) {{ return slamjac::{k['name']}<S>(a..., jacobians...); }}, x);",
                  "  }"]
    if k.get("linearizations"):
        lines += _linearization_traits(k, jacobians, residual_rows=main_rows(k))
    lines.append("};")
    return "\n".join(lines)


def main_rows(k) -> int:
    return next(o for o in k["outputs"] if o["main"])["shape"][0]


_CALL = {"none": "", "scalar": "w, ", "sqrt_info": "W, "}


def _offset(start: int, var: str) -> str:
    """C++ for the index start + var."""
    return f"{start} + {var}" if start else var


def _linearization_traits(k, jacobians, residual_rows) -> list[str]:
    """The members a kernel with linearizations adds (module doc)."""
    m, lins = residual_rows, k["linearizations"]
    blocks = [o for o in lins[0]["outputs"] if not o["main"]]        # cost, H…, g…
    for lin in lins[1:]:
        assert [o["name"] for o in lin["outputs"] if not o["main"]] == [o["name"] for o in blocks]
    sizes = [o["shape"][1] for o in jacobians]
    names = [o["name"][2:] if o["name"].startswith("J_") else o["name"] for o in jacobians]
    start = {a: sum(sizes[:i]) for i, a in enumerate(names)}
    n = sum(sizes)
    lines = [f"  static constexpr int kResidualRows = {m}, kTangentSize = {n};",
             f"  static constexpr std::array<const char*, {len(lins)}> kLinearizationForms = {{"
             f"{_names(lin['weight'] for lin in lins)}}};",
             f"  static constexpr std::array<const char*, {len(blocks)}> kBlockNames = {{"
             f"{_names(o['name'] for o in blocks)}}};",
             "  template <typename S>",
             f"  using Blocks = std::tuple<{', '.join(_eigen('array', o['shape'] + [1] * (2 - len(o['shape']))) for o in blocks)}>;",
             "  template <typename S>",
             f"  static Eigen::Matrix<S, {m}, 1> Linearize(std::size_t form, const Inputs<S>& x, S w,",
             f"                                       const Eigen::Matrix<S, {m}, {m}>& W, Blocks<S>* b) {{",
             "    static_cast<void>(w);",
             "    static_cast<void>(W);",
             "    return std::apply([&](const auto&... a) {",
             f"      return std::apply([&](auto&... o) -> Eigen::Matrix<S, {m}, 1> {{",
             "        switch (form) {"]
    for i, lin in enumerate(lins):
        label = f"case {i}" if i + 1 < len(lins) else "default"
        lines.append(f"          {label}: return slamjac::{lin['name']}<S>(a..., {_CALL[lin['weight']]}&o...);")
    lines += ["        }",
              "      }, *b);",
              "    }, x);",
              "  }",
              "  template <typename S>",
              f"  static void Assemble(const Blocks<S>& b, Eigen::Matrix<double, {n}, {n}>* H,",
              f"                       Eigen::Matrix<double, {n}, 1>* g) {{"]
    diagonal = []
    for index, o in enumerate(blocks):
        name = o["name"]
        if name.startswith("H_"):
            a, b = next((a, b) for a in names for b in names if name == f"H_{a}_{b}")
            ra, rb = sizes[names.index(a)], sizes[names.index(b)]   # kernels.json: 6×1 is [6]
            # coefficient loops, not fixed-size block assignments: the same values, and
            # no Eigen expression to instantiate per block shape and scalar
            ar, bc = _offset(start[a], "r"), _offset(start[b], "c")
            mirror = (f" (*H)({_offset(start[b], 'c')}, {_offset(start[a], 'r')}) = (*H)({ar}, {bc});"
                      if a != b else "")
            lines += [f"    for (int r = 0; r < {ra}; ++r)",
                      f"      for (int c = 0; c < {rb}; ++c) {{",
                      f"        (*H)({ar}, {bc}) = double(std::get<{index}>(b)(r, c));{mirror}",
                      "      }"]
            if a == b:
                diagonal.append(index)
        elif name.startswith("g_"):
            a = name[2:]
            lines.append(f"    for (int r = 0; r < {o['shape'][0]}; ++r) "
                         f"(*g)({_offset(start[a], 'r')}) = double(std::get<{index}>(b)(r, 0));")
    lines += ["  }",
              "  template <typename S>",
              "  static bool DiagonalBlocksSymmetric(const Blocks<S>& b) {",
              "    return " + " && ".join(f"std::get<{i}>(b) == std::get<{i}>(b).transpose()"
                                          for i in diagonal) + ";",
              "  }"]
    return lines


def header(family, kernels) -> str:
    body = "\n\n".join(kernel_traits(k) for k in kernels)
    headers = [k["cpp_header"] for k in kernels]
    headers += sorted({lin["cpp_header"] for k in kernels for lin in k.get("linearizations", ())})
    includes = "\n".join(f'#include "{h}"' for h in headers)
    return f"""// Generated by cpp_tests/kernel_traits.py from kernels.json — do not edit.
// The {family} kernels: the names, types and call a test descriptor needs (kernel_harness.h).
#pragma once

#include <array>
#include <cstddef>
#include <tuple>

#include <Eigen/Core>
#include <Eigen/Geometry>

{includes}

namespace slamjac_test {{
namespace traits {{

{body}

}}  // namespace traits
}}  // namespace slamjac_test
"""


def main(argv) -> int:
    if len(argv) != 3:
        print(__doc__.split("Usage: ")[1].strip(), file=sys.stderr)
        return 2
    kernels = json.loads(Path(argv[1]).read_text(encoding="utf-8"))
    families: dict[str, list] = {}
    for k in kernels:
        families.setdefault(k["family"], []).append(k)
    folder = Path(argv[2]) / "kernel_traits"
    folder.mkdir(parents=True, exist_ok=True)
    for family, members in families.items():
        out, text = folder / f"{family}.h", header(family, members)
        if not out.exists() or out.read_text(encoding="utf-8") != text:
            out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
