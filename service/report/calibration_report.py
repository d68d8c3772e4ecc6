"""The calibration report: one self-contained HTML file (no asset from outside: the
figures are inline SVG, the style is in the page), printable to A4.

Page 1 says what a reader decides on: the arm, the poses used and rejected, the errors
before and after calibration (fit, hold-out, cross-validation), the conformity statement
with its rule, the global test and the warnings.  Then the parameter table with
uncertainties, what could not be identified and why, the validation per pose with its
figures (error per pose before and after; the histogram of the errors after), the ISO 9283
figures of repeated poses and the rejected poses.
"""

from __future__ import annotations

import datetime as _dt
import html
import io
from typing import Any

from matplotlib.figure import Figure

_CSS = """
@page { size: A4; margin: 16mm 14mm; }
body { font: 10pt/1.35 sans-serif; color: #111; max-width: 190mm; margin: auto; }
h1 { font-size: 16pt; margin: 0 0 4pt; } h2 { font-size: 12pt; margin: 14pt 0 4pt; }
table { border-collapse: collapse; margin: 4pt 0; } td, th { border: 1px solid #bbb;
padding: 1pt 5pt; text-align: right; } th { background: #eee; } td.l, th.l { text-align: left; }
.verdict { font-weight: bold; padding: 4pt 8pt; border: 2px solid #333; display: inline-block; }
.warn { color: #8a4b00; } .page { page-break-after: always; } figure { margin: 4pt 0; }
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _num(x: Any, digits: int = 4) -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return _e(x)


def _table(head: list[str], rows: list[list[Any]], left: int = 1) -> str:
    th = "".join(f'<th class="{"l" if i < left else ""}">{_e(h)}</th>' for i, h in enumerate(head))
    body = "".join(
        "<tr>"
        + "".join(f'<td class="{"l" if i < left else ""}">{_num(c)}</td>' for i, c in enumerate(r))
        + "</tr>"
        for r in rows
    )
    return f"<table><tr>{th}</tr>{body}</table>"


def _svg(fig: Figure) -> str:
    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight")
    text = buf.getvalue()
    return text[text.index("<svg") :]


def validation_set(a: dict[str, Any]) -> tuple[str, list[dict[str, Any]]]:
    """The validation poses a figure shows: the hold-out's, else those not selected."""
    for key in ("holdout", "not_selected"):
        block = a["validation"].get(key)
        if block:
            return key, block["per_pose"]
    raise ValueError("a validation figure needs validation poses: give holdout_csv, or a selection")


def validation_figure(a: dict[str, Any]) -> Figure:
    """Each validation pose's error before and after calibration, and the histogram of
    the errors after (a robot_calibration answer)."""
    label, per_pose = validation_set(a)
    return _figure(per_pose, "hold-out pose" if label == "holdout" else "pose not selected")


def _figure(per_pose: list[dict[str, Any]], xlabel: str = "validation pose") -> Figure:
    before = [p["before_mm"] for p in per_pose]
    after = [p["after_mm"] for p in per_pose]
    fig = Figure(figsize=(7.2, 2.6))
    ax1, ax2 = fig.subplots(1, 2)
    x = range(len(per_pose))
    ax1.bar([i - 0.2 for i in x], before, 0.4, label="before", color="#bbb")
    ax1.bar([i + 0.2 for i in x], after, 0.4, label="after", color="#1f5fa8")
    ax1.set_xlabel(xlabel)
    ax1.set_ylabel("position error, mm")
    ax1.legend(frameon=False)
    ax2.hist(after, bins=min(20, max(5, len(after) // 3)), color="#1f5fa8")
    ax2.set_xlabel("error after calibration, mm")
    ax2.set_ylabel("poses")
    fig.tight_layout()
    return fig


def _figures(per_pose: list[dict[str, Any]]) -> str:
    return f"<figure>{_svg(_figure(per_pose))}</figure>"


def _summary_rows(a: dict[str, Any]) -> list[list[Any]]:
    rows = []
    fit = a["fit"]
    rows.append(
        [
            "identification poses (fit)",
            fit["before"]["mean_mm"],
            fit["after"]["mean_mm"],
            fit["after"]["rms_mm"],
            fit["after"]["max_mm"],
            fit["after"]["poses"],
        ]
    )
    for label, key in (
        ("hold-out poses", "holdout"),
        ("poses not selected", "not_selected"),
        ("k-fold cross-validation", "kfold"),
    ):
        v = a["validation"].get(key)
        if v:
            rows.append(
                [
                    label,
                    v["before"]["mean_mm"],
                    v["after"]["mean_mm"],
                    v["after"]["rms_mm"],
                    v["after"]["max_mm"],
                    v["after"]["poses"],
                ]
            )
    return rows


def report_html(a: dict[str, Any], title: str | None = None) -> str:
    """The report of a ``robot_calibration`` answer (a dict of its JSON)."""
    st = a["statistics"]
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    name = title or f"Calibration of {a['robot']}"
    out = [
        f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{_e(name)}"
        f"</title><style>{_CSS}</style></head><body><div class='page'>",
        f"<h1>{_e(name)}</h1><p>caldoe, {stamp}. Status: <b>{_e(a['status'])}</b> after "
        f"{a['iterations']} iterations; {a['poses']['used']} of {a['poses']['readings']} "
        f"readings used, {a['poses']['rejected']} rejected by data snooping.</p>",
        "<h2>Position errors (mean of |e|), mm</h2>",
        _table(["set", "before", "after", "RMS after", "max after", "poses"], _summary_rows(a)),
    ]
    for key in ("holdout", "not_selected"):
        conf = (a["validation"].get(key) or {}).get("conformity")
        if conf:
            out.append(
                f"<h2>Conformity ({_e(key)}), tolerance {conf['tolerance_mm']:g} mm</h2>"
                f"<p class='verdict'>{_e(conf['statement'])}</p><p>{conf['conforming']} conform, "
                f"{conf['not_conforming']} do not, {conf['inconclusive']} inconclusive. "
                f"{_e(conf['rule'])}.</p>"
            )
    passed = "passes" if st["global_test_passed"] else "fails"
    out.append(
        f"<h2>Statistics</h2><p>Global test {passed}: Omega = {_num(st['omega'])}, "
        f"f = {st['dof']}, chi2 quantile {_num(st['chi2_quantile'])}, s0 = {_num(st['sigma0'])}"
        f"{' (standard deviations scaled by s0)' if st['std_scaled'] else ''}. Condition "
        f"number of the identified set: {_num(a['identifiability']['condition_number'])} "
        f"(rank tolerance {a['identifiability']['rank_tolerance']:g}).</p>"
    )
    if a["warnings"]:
        out.append(
            "<h2>Warnings</h2><ul>"
            + "".join(f"<li class='warn'>{_e(w)}</li>" for w in a["warnings"])
            + "</ul>"
        )
    out.append("</div><h2>Parameters</h2>")
    out.append(
        _table(
            ["parameter", "unit", "nominal", "calibrated", "correction", "std"],
            [
                [p["name"], p["unit"], p["nominal"], p["value"], p["correction"], p["std"]]
                for p in a["parameters"]
                if p["identified"]
            ],
            left=2,
        )
    )
    dep = a["identifiability"]["not_identified"]
    if dep:
        out.append(
            "<h2>Not identified</h2><ul>"
            + "".join(f"<li>{_e(d['words'])}</li>" for d in dep)
            + "</ul>"
        )
    for key, label in (("holdout", "hold-out"), ("not_selected", "poses not selected")):
        v = a["validation"].get(key)
        if not v:
            continue
        out.append(f"<h2>Validation on the {label} poses</h2>")
        out.append(_figures(v["per_pose"]))
        out.append(
            _table(
                ["pose", "CSV line", "before, mm", "after, mm"],
                [[p["pose"], p["line"], p["before_mm"], p["after_mm"]] for p in v["per_pose"]],
            )
        )
        if v.get("iso9283"):
            out.append(
                "<h3>ISO 9283 pose accuracy and repeatability</h3>"
                + _table(
                    ["pose", "target", "repeats", "AP, mm", "RP, mm"],
                    [
                        [r["pose"], r["target"], r["repeats"], r["AP_mm"], r["RP_mm"]]
                        for r in v["iso9283"]
                    ],
                    left=2,
                )
            )
    if a["rejected"]:
        out.append(
            "<h2>Rejected poses (data snooping)</h2>"
            + _table(
                ["pose", "CSV line", "F", "quantile"],
                [[r["pose"], r["line"], r["F"], r["quantile"]] for r in a["rejected"]],
            )
        )
    out.append("<h2>DH table</h2>")
    rows = a["dh_table"]
    head = list(rows[0])
    out.append(_table(head, [[r[h] for h in head] for r in rows], left=3))
    out.append("</body></html>")
    return "\n".join(out)
