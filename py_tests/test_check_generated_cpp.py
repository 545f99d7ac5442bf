"""scripts/check_generated_cpp.py: the include block a header's unit may take precompiled.

A clang++ unit of one header starts from a precompiled header of that header's own leading
#include block; the self-containment check holds only if the block is exactly a prefix of
what the header includes itself, before anything else it does. (No compiler runs here: the
compiles are scripts/test.sh's stage.)
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"


def _script():
    spec = importlib.util.spec_from_file_location("check_generated_cpp", ROOT / "scripts" / "check_generated_cpp.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


leading_includes = _script().leading_includes

HEAD = "// SPDX-License-Identifier: Apache-2.0\n// a comment\n\n#pragma once\n\n"


@pytest.mark.parametrize("text, block", [
    (HEAD + "#include <cmath>\n#include <type_traits>\n\n#include <Eigen/Core>\n\nnamespace a {}\n",
     ("cmath", "type_traits", "Eigen/Core")),
    # the block ends at the first line that is not a <...> include: a quoted one, a macro
    (HEAD + "#include <cmath>\n#include \"mine.h\"\n#include <Eigen/Core>\n", ("cmath",)),
    (HEAD + "#include <cmath>\n#define EIGEN_MPL2_ONLY\n#include <Eigen/Core>\n", ("cmath",)),
])
def test_the_block_is_the_headers_own_first_includes(text, block):
    assert leading_includes(text) == block


@pytest.mark.parametrize("text", [
    # a macro before the includes could change what they declare: no PCH
    HEAD.replace("#pragma once", "#define EIGEN_DEFAULT_TO_ROW_MAJOR\n#pragma once") + "#include <Eigen/Core>\n",
    HEAD + "#include \"mine.h\"\n#include <Eigen/Core>\n",
    # an unguarded header is not a no-op when the header includes it again
    HEAD + "#include <cassert>\n#include <Eigen/Core>\n",
    # #pragma once after an include: the includes would be read before it
    "#include <cmath>\n#pragma once\n",
    HEAD + "namespace a {}\n",
])
def test_no_block_when_anything_else_comes_first(text):
    assert leading_includes(text) is None


def test_every_generated_header_has_a_block_it_starts_with():
    # the committed headers all take a PCH (the stage's saving), and each block is the
    # header's first #include lines in order
    headers = {k["cpp_header"] for k in json.loads((GENERATED / "kernels.json").read_text(encoding="utf-8"))}
    for header in sorted(headers):
        text = (GENERATED / "cpp" / "include" / header).read_text(encoding="utf-8")
        block = leading_includes(text)
        assert block, header
        includes = [line.strip() for line in text.splitlines() if line.strip().startswith("#include")]
        assert includes[:len(block)] == [f"#include <{name}>" for name in block], header
