"""Where the tests find things: the repository and the third-party models beside it.

The one definition of the path to ``../shared`` (present on the developers' machines and
in CI, absent for a user who has only the repository).
"""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
"""The repository root."""
MODELS = REPO / "models"
"""The shipped robots."""
MENAGERIE = REPO.parent / "shared" / "models" / "menagerie"
"""Third-party robots (MuJoCo Menagerie, mesh-free copies) beside the repository."""


def menagerie(file: str) -> Path:
    """The path of a third-party model, or skip the test (with the reason) when absent."""
    path = MENAGERIE / file
    if not path.is_file():
        pytest.skip(f"{path} is absent (third-party models live beside the repository)")
    return path


def require_menagerie() -> None:
    """Skip the calling test when the third-party models are absent."""
    if not MENAGERIE.is_dir():
        pytest.skip(f"../shared/models/menagerie not present ({MENAGERIE})")
