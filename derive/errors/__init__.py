"""One module per error family of the notes. Each exposes ``FAMILY`` (its name),
``SECTION`` (the notes' section, e.g. "3") and ``KERNELS`` (a tuple of KernelSpec).

Modules are discovered, so a new family is one new file here; they are ordered as the
notes order their sections.
"""

import pkgutil
from importlib import import_module


def section_key(section: str) -> tuple[int, ...]:
    return tuple(int(part) for part in str(section).split("."))


def discover(package_name: str, package_path) -> dict:
    """{FAMILY: module} for every module of a package, in the notes' section order."""
    modules = [import_module(f"{package_name}.{info.name}")
               for info in pkgutil.iter_modules(package_path) if not info.name.startswith("_")]
    modules.sort(key=lambda m: (section_key(m.SECTION), m.FAMILY))
    return {m.FAMILY: m for m in modules}


def families():
    """{family name: module}, in the notes' order."""
    return discover(__name__, __path__)
