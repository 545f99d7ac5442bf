"""Per-family test pieces for py_tests/test_kernels_fd.py: one module per error family,
each with sample(meta, n, rng), reference(meta, inputs) and scale(meta, inputs)."""
