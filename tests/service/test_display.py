"""Rounding to the uncertainty (GUM 7.2.6) as the CLI's tables show it."""

from __future__ import annotations

import pytest

from caldoe.service.report import display


@pytest.mark.parametrize(
    ("u", "text", "places"),
    [
        (0.35, "0.35", 2),  # GUM 7.2.2's example: u = 0.35 mg
        (0.0090457, "0.0090", 4),
        (0.0999, "0.10", 2),  # rounding up a decade keeps two digits
        (9.96, "10", 0),
        (1234.0, "1200", -2),
        (0.0, "0", 0),
    ],
)
def test_two_significant_digits(u: float, text: str, places: int) -> None:
    assert display.significant(u) == (text, places)


def test_the_value_follows_its_uncertainty() -> None:
    assert display.value_with_uncertainty(100.02147, 0.00035) == "100.02147"  # GUM 7.2.2
    assert display.value_with_uncertainty(1724.7785104, 0.06114) == "1724.779"
    # zero by geometry: zero to the uncertainty's places, with no sign
    assert display.value_with_uncertainty(-2.5444437e-14, 0.002505) == "0.0000"
    assert display.value_with_uncertainty(-0.4, 25.0) == "0"
    assert display.value_with_uncertainty(123456.0, 1234.0) == "123500"


def test_angles_in_arcseconds_and_small_lengths_in_micrometres() -> None:
    assert display.uncertainty(0.009045667, "deg") == "33 arcsec (0.0090 deg)"
    assert display.uncertainty(0.2378, "mm") == "240 µm"
    assert display.uncertainty(2.5, "mm") == "2.5 mm"
    assert display.uncertainty(0.012, "N/mm") == "0.012 N/mm"


def test_an_identification_table_rounds_to_the_uncertainty_and_names_the_unidentifiable() -> None:
    """Y_c1 printed as 2499.99 beside u 0.00349 (6 significant figures), and a parameter
    the data cannot identify as u 0 (issue 37)."""
    from types import SimpleNamespace

    from caldoe.service.report.tables import _parameters_table

    params = [
        SimpleNamespace(
            name="Y_c1",
            thesis_name="Y_c1",
            unit="mm",
            nominal=2500.0,
            value=2499.993512,
            std=0.00349,
        ),
        SimpleNamespace(
            name="theta5", thesis_name=None, unit="deg", nominal=0.0, value=-22.4, std=0.0
        ),
    ]
    rows = {line.split()[0]: line for line in _parameters_table(params, True).splitlines()}
    assert "2499.9935" in rows["Y_c1"] and "0.0035" in rows["Y_c1"]
    assert rows["theta5"].rstrip().endswith("not identifiable")  # its u column
