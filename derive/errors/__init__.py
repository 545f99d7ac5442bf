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


# The families of a run that names its own (generate --family: derive.families.use), or
# None: the project's.
_SELECTED: dict | None = None


def families():
    """{family name: module}: the project's, in the notes' order, or those a run named
    (derive.families.use), in the order named."""
    if _SELECTED is not None:
        return dict(_SELECTED)
    return discover(__name__, __path__)


def selected() -> bool:
    """Whether the run's families were named by the user (derive.families.use): such a run
    has no notes audit and does not use the derivation cache."""
    return _SELECTED is not None
