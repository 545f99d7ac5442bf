"""The C++ linearization checks cannot be skipped silently.

kernel_harness.h runs CheckLinearizations for a kernel whose traits (cpp_tests/kernel_traits.py,
from kernels.json) have kLinearizationForms, and GTEST_SKIPs (passing) one without: a traits
generator that dropped a kernel's linearizations, or one weight form, would leave them
untested in C++ with every test green. So: the traits headers that kernel_traits.py writes
from generated/kernels.json name, for every kernel, exactly the linearizations kernels.json
lists for it (forms in order, the switch calling each form's function with its weight, the
blocks, the header included), and none for a kernel without; and a C++ family test
declares a descriptor for every kernel with linearizations. Text only: no compiler.
"""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.numpy_only

REPO = Path(__file__).resolve().parents[1]
KERNELS = json.loads((REPO / "generated" / "kernels.json").read_text(encoding="utf-8"))
FAMILIES = sorted({k["family"] for k in KERNELS})
WEIGHT_ARGUMENT = {"none": "", "scalar": "w, ", "sqrt_info": "W, "}


def traits_module():
    spec = importlib.util.spec_from_file_location("kernel_traits", REPO / "cpp_tests" / "kernel_traits.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def structs(text):
    """{struct name: its body} of a traits header."""
    return dict(re.findall(r"^struct (\w+) \{\n(.*?)^\};", text, flags=re.S | re.M))


def string_array(body, member):
    """The strings of `static constexpr std::array<const char*, n> member = {...}`, and n."""
    found = re.search(rf"std::array<const char\*, (\d+)> {member} = \{{([^}}]*)\}};", body)
    if found is None:
        return None
    return int(found.group(1)), re.findall(r'"([^"]*)"', found.group(2))


def check_traits(family, module):
    text = module.header(family, [k for k in KERNELS if k["family"] == family])
    bodies = structs(text)
    for k in (k for k in KERNELS if k["family"] == family):
        body = bodies.get(k["name"])
        assert body is not None, f"no traits struct for {k['name']}"
        lins = k.get("linearizations", ())
        forms = string_array(body, "kLinearizationForms")
        if not lins:
            assert forms is None, f"{k['name']} has no linearizations but its traits list {forms}"
            continue
        assert forms == (len(lins), [lin["weight"] for lin in lins]), (
            f"{k['name']}: traits kLinearizationForms {forms}, kernels.json "
            f"{[lin['weight'] for lin in lins]} (a form the traits drop is never tested in C++)")
        # form i of the switch calls linearization i with its weight argument
        calls = re.findall(r"(case \d+|default): return slamjac::(\w+)<S>\(a\.\.\., ((?:w|W)?,? ?)&o\.\.\.\);", body)
        labels = [f"case {i}" for i in range(len(lins) - 1)] + ["default"]
        assert calls == [(label, lin["name"], WEIGHT_ARGUMENT[lin["weight"]])
                         for label, lin in zip(labels, lins)], f"{k['name']}: Linearize's switch {calls}"
        blocks = [o["name"] for o in lins[0]["outputs"] if not o["main"]]
        assert string_array(body, "kBlockNames") == (len(blocks), blocks), k["name"]
        for lin in lins:
            assert f'#include "{lin["cpp_header"]}"' in text, f"{lin['cpp_header']} not included"


@pytest.mark.parametrize("family", FAMILIES)
def test_traits_name_every_linearization_kernels_json_lists(family):
    check_traits(family, traits_module())


def test_a_cpp_test_declares_every_linearized_kernel():
    # a kernel with no descriptor in any family test is not tested in C++ at all
    sources = "\n".join(p.read_text(encoding="utf-8") for p in sorted((REPO / "cpp_tests").glob("test_*.cpp")))
    missing = [k["name"] for k in KERNELS if k.get("linearizations")
               and not re.search(rf"\b{k['name']}\b", sources)]
    assert not missing, f"no C++ test descriptor names {missing}"


@pytest.mark.parametrize("drop", ["the last form", "every form"])
def test_the_check_sees_a_traits_generator_that_drops_linearizations(drop):
    # kernel_traits.py with its per-kernel function patched to lose the linearizations of
    # the first kernel that has several (as a bug in it would): check_traits must fail
    module = traits_module()
    victim = next(k["name"] for k in KERNELS if len(k.get("linearizations", ())) > 1)
    real = module.kernel_traits

    def buggy(k):
        if k["name"] == victim:
            k = dict(k, linearizations=k["linearizations"][:-1] if drop == "the last form" else [])
        return real(k)
    module.kernel_traits = buggy
    family = next(k["family"] for k in KERNELS if k["name"] == victim)
    with pytest.raises(AssertionError, match=f"{victim}"):
        check_traits(family, module)
