"""Find the data shipped with qpik (robot models and experiment specs).

In an installed wheel they live inside the package (``qpik/_data/models``); in a source
checkout (editable install) they are the repository's top-level ``models/`` and
``tasks/`` folders.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Literal

from .._errors import ModelError

DataKind = Literal["models", "tasks"]


def data_dir(kind: DataKind) -> Path:
    """Return the folder holding the shipped ``models`` or ``tasks`` (specs)."""
    packaged = resources.files("qpik") / "_data" / kind
    if packaged.is_dir():
        return Path(str(packaged))
    checkout = Path(__file__).resolve().parents[3] / kind
    if checkout.is_dir():
        return checkout
    raise ModelError(f"qpik's shipped {kind}/ folder was not found (broken install?)")
