"""Where the SPHERE benchmarks find the data: --sphere, else $GREENLOC_SPHERE, else
<project root>/../shared/sphere."""

from __future__ import annotations

import os
from pathlib import Path


def data_folder(given: str | None) -> Path:
    """The SPHERE data folder: ``given``, else ``$GREENLOC_SPHERE``, else the shared copy
    beside the project."""
    if given:
        return Path(given)
    env = os.environ.get("GREENLOC_SPHERE")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1].parent / "shared" / "sphere"
