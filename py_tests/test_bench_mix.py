"""bench/run.py's instruction-mix diagnostic: the classes and the callgrind/objdump join."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def bench_run():
    spec = importlib.util.spec_from_file_location("bench_run", ROOT / "bench" / "run.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_run"] = module          # dataclasses look their module up there
    spec.loader.exec_module(module)
    yield module
    del sys.modules["bench_run"]


@pytest.mark.parametrize("mnemonic, operands, expected", [
    ("mulsd", "%xmm1,%xmm0", "arithmetic"),
    ("subps", "0x10(%rdi),%xmm2", "arithmetic"),     # a memory operand: still arithmetic
    ("xorpd", "%xmm3,%xmm1", "arithmetic"),          # a sign flip
    ("movapd", "%xmm1,%xmm2", "copies"),
    ("movss", "0x8(%rdi),%xmm0", "memory"),
    ("movups", "%xmm0,0xd0(%rsi)", "memory"),
    ("stos", "%rax,%es:(%rdi)", "memory"),
    ("unpcklpd", "%xmm2,%xmm1", "shuffles"),
    ("movl", "$0x0,%eax", "other"),
    ("call", "1030 <sinf@plt>", "other"),
])
def test_instruction_classes(bench_run, mnemonic, operands, expected):
    assert bench_run.instruction_class(mnemonic, operands) == expected


def test_mix_joins_callgrind_costs_with_the_executables_mnemonics(bench_run, tmp_path, monkeypatch):
    exe = tmp_path / "kernel_bin"
    listing = """
0000000000001000 <kernel_x>:
    1000:	mulsd  %xmm1,%xmm0
    1004:	movapd %xmm0,%xmm2
    1008:	movsd  %xmm2,0x8(%rsi)
    100c:	call   2000 <sin@plt>
    1011:	ret
"""
    monkeypatch.setattr(bench_run, "run", lambda cmd, **kw: subprocess.CompletedProcess(cmd, 0, listing, ""))
    # Relative addresses, a call (its inclusive cost line is not the call instruction's own),
    # and the callee in another object (counted as "other", though its address is one of ours).
    (tmp_path / "cg.out").write_text(f"""positions: instr line
events: Ir
ob=(1) {exe}
fn=(1) kernel_x
0x1000 10 3
+4 * 3
+4 * 3
+4 * 3
cob=(2) /usr/lib/libm.so.6
cfn=(2) sin
calls=3 0x1000 0
* * 120
+5 * 3
ob=(2)
fn=(2)
0x1000 0 120
""")
    mix = bench_run.instruction_mix(exe, tmp_path / "cg.out")
    assert mix == {"arithmetic": 3, "copies": 3, "memory": 3, "shuffles": 0, "other": 3 + 3 + 120}
