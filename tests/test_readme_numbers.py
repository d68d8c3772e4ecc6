"""The README's numbers are the examples' answers: each sentence that quotes an answer is
regenerated here from the example and must stand in the README as written (issue 40:
"smallest r 0.0604" had been printed as 0.061)."""

from __future__ import annotations

import json
from pathlib import Path

from caldoe.optim.network_design.study import run

ROOT = Path(__file__).resolve().parents[1]


def _readme() -> str:
    return " ".join((ROOT / "README.md").read_text().split())  # line breaks as spaces


def test_the_network_design_examples_trade_off_as_the_readme_quotes_it() -> None:
    out = run(json.loads((ROOT / "examples" / "network_design.json").read_text()))
    rows = {r["K"]: r for r in out["trade_off"]}
    assert rows[1]["status"] == "infeasible" and rows[2]["status"] == "not_found"
    three, four = rows[3], rows[4]
    sentence = (
        f"three reach {1000 * three['objective']:.1f} um on the worst target (worst MDB "
        f"{three['worst_mdb_mm']:.3f} mm, smallest r {three['smallest_r']:.3f}); the fourth "
        f"buys {1000 * four['buys']:.1f} um more ({1000 * four['objective']:.1f} um, "
        f"{out['improvement']:.2f} times better than the request's layout)"
    )
    assert sentence in _readme(), sentence
