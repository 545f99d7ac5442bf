"""The error every malformed definition raises: a kernel spec (derive/kernel.py), a formula
transcription (derive/notes/), a group-element product (derive/chain_rule.py). The command
line reports it as one line naming what was wrong."""

from __future__ import annotations


class SpecError(ValueError):
    """A kernel or formula definition is malformed (reported as one clear line)."""
