"""Example requests, one per study (``<study>.json``), installed with the package.

They are the README's examples and the lab designer page's starting forms: a study's
example analyzes as it stands, so a newcomer's first click gives an answer.  This module
only reads them; it knows nothing of the studies.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

FOLDER = Path(__file__).parent


def request(study: str) -> dict[str, Any] | None:
    """The example request of ``study`` without its ``study`` key, or None when there is
    no ``<study>.json``."""
    path = FOLDER / f"{study}.json"
    if not path.is_file():
        return None
    body = json.loads(path.read_text(encoding="utf-8"))
    body.pop("study", None)
    return body  # type: ignore[no-any-return]
