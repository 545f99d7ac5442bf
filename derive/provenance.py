"""Where a generated file came from: the slamjac version and a hash of the sources.

Contract:

* ``source_hash()`` is the first ``HASH_LENGTH`` hex digits of a SHA-256 over the
  generator's sources: every ``*.py`` file under the ``derive`` package folder (the
  kernel definitions, the notes' transcriptions in ``derive/notes/``, the code generator,
  the audit) and every ``*.j2`` file under the template folder that generation reads
  (``codegen.render.template_dir()``, which honours ``SLAMJAC_TEMPLATES``). ``__pycache__``
  folders are skipped. The files are taken in a fixed order (sorted by their path
  relative to their root, ``/``-separated), and each contributes its root's label, that
  relative path and its bytes, with CRLF line ends read as LF. Nothing else enters:
  no absolute path, time, host or environment variable, so the same sources give the
  same hash on every machine and checkout.
* ``provenance()`` is the line every generated file carries:
  ``slamjac <version> (sources <hash>)``, also what ``slamjac --version`` prints.
* Templates write ``TOKEN`` where that line goes; ``stamp()`` replaces it in one final
  step over every rendered file (``pipeline.render_files``, which ``generate`` and
  ``check`` both use), so what is rendered per family — and may be cached — never holds
  a hash.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from . import __version__

TOKEN = "@SLAMJAC_PROVENANCE@"
HASH_LENGTH = 12

PACKAGE_DIR = Path(__file__).resolve().parent


def _source_files(root: Path, pattern: str) -> list[tuple[str, Path]]:
    files = [p for p in root.rglob(pattern) if p.is_file() and "__pycache__" not in p.relative_to(root).parts]
    return sorted((p.relative_to(root).as_posix(), p) for p in files)


def source_hash(package_dir: Path | None = None, template_dir: Path | None = None) -> str:
    """The short hash of the generator's sources (see the module docstring)."""
    if template_dir is None:
        from .codegen.render import template_dir as current_template_dir
        template_dir = current_template_dir()
    digest = hashlib.sha256()
    for label, root, pattern in (("derive", package_dir or PACKAGE_DIR, "*.py"),
                                 ("templates", Path(template_dir), "*.j2")):
        for rel, path in _source_files(root, pattern):
            data = path.read_bytes().replace(b"\r\n", b"\n")
            for part in (label.encode(), rel.encode("utf-8"), str(len(data)).encode(), data):
                digest.update(part)
                digest.update(b"\0")
    return digest.hexdigest()[:HASH_LENGTH]


def provenance(package_dir: Path | None = None, template_dir: Path | None = None) -> str:
    """`slamjac <version> (sources <hash>)`."""
    return f"slamjac {__version__} (sources {source_hash(package_dir, template_dir)})"


def stamp(files: dict, line: str) -> dict:
    """`files` ({path: text}) with every TOKEN replaced by `line`, in the same order.
    Files without the token (JSON cannot hold a comment) are returned unchanged."""
    return {path: text.replace(TOKEN, line) for path, text in files.items()}
