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
#: Studies whose page example has a name of its own (they have several examples).
DEFAULT_EXAMPLE = {"network": "network_tracker", "network_design": "network_design_cell"}


def request(study: str) -> dict[str, Any] | None:
    """The example request of ``study`` without its ``study`` key, or None when there is
    no ``<study>.json`` (:data:`DEFAULT_EXAMPLE` names the others')."""
    path = FOLDER / f"{DEFAULT_EXAMPLE.get(study, study)}.json"
    if not path.is_file():
        return None
    body = json.loads(path.read_text(encoding="utf-8"))
    body.pop("study", None)
    return body  # type: ignore[no-any-return]
