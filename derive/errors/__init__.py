"""One module per error family of the notes. Each exposes ``FAMILY`` (its name),
``SECTION`` and ``KERNELS`` (a tuple of KernelSpec)."""

from importlib import import_module

FAMILY_MODULES = ("reprojection",)


def families():
    """{family name: module}, in the notes' order."""
    return {name: import_module(f"{__name__}.{name}") for name in FAMILY_MODULES}
