"""Verification of generated kernels, as a feature (``slamjac verify``).

Given a family module (an object with ``FAMILY`` and ``KERNELS``, the KernelSpecs) and the
output folder generation wrote for it, :func:`derive.verify.run.verify_family` checks every
kernel on seeded random samples: each Jacobian against central finite differences on the
manifold through its declared retraction, the batched call against per-sample calls, float32
against float64, and (optionally) the C++ headers, compiled alone at -Werror and run on the
same samples as NumPy.

Modules:

* ``manifold`` — the retractions x ⊞ δ in NumPy (one sample), by the names kernels.json
  uses; NumPy only.
* ``samplers`` — a sampler per input kind (rotation, quaternion, vector, scalar,
  intrinsics, matrix), honouring an input's declared ``domain``; NumPy only.
* ``fd`` — the finite-difference Jacobian and its scale-aware tolerance; NumPy only.
* ``domain`` — a kernel's declared domain (predicates on inputs and ``let`` intermediates)
  compiled to a NumPy test, for rejection sampling (needs SymPy).
* ``cpp`` — the C++ checks (a compiler and Eigen).
* ``run`` — the checks per kernel and the table ``slamjac verify`` prints.

This package imports nothing at import time, so the NumPy-only modules load without SymPy
(the project's own NumPy-only tests use ``manifold`` and ``fd``).
"""
