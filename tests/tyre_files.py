"""Tyre property files for tests: written from a dict of ``.tir`` values."""

from __future__ import annotations

from pathlib import Path


def write_tir(path: Path, values: dict) -> Path:
    """A ``.tir`` file at ``path`` holding ``values`` (key → number); returns ``path``."""
    path.write_text("[MODEL]\n" + "".join(f"{k} = {v!r}\n" for k, v in values.items()))
    return path
