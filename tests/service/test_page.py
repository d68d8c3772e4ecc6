"""The lab designer page and the offline docs, in a real browser against a real server.

Playwright drives Debian's Chromium (``/usr/bin/chromium``; the README's test command
installs the package when it is absent: never ``playwright install``).  Every request the
browser makes outside loopback is blocked and recorded, as on an offline lab network.
Screenshots of each state go to ``test-artifacts/`` (``CALDOE_TEST_ARTIFACTS``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import httpx
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
ARTIFACTS = Path(os.environ.get("CALDOE_TEST_ARTIFACTS", ROOT / "test-artifacts"))
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
#: The flags that keep Chromium from calling home (its connections fail on a closed
#: network, many at a time), as the machine's notes give them.
CHROMIUM_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """``caldoe serve`` as a user starts it (its own job store, two local workers)."""
    port = _free_port()
    tmp = tmp_path_factory.mktemp("page")
    log = (tmp / "serve.log").open("w")
    env = {**os.environ, "CALDOE_DB_PATH": str(tmp / "jobs.sqlite"), "CALDOE_WORKERS": "2"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "caldoe", "serve", "--port", str(port), "--no-warm"],
        stderr=log,
        env=env,
        start_new_session=True,
    )
    url = f"http://127.0.0.1:{port}"
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end:
        try:
            if httpx.get(f"{url}/v1/health", timeout=1).status_code == 200:
                break
        except httpx.TransportError:
            time.sleep(0.2)
    else:
        os.killpg(proc.pid, signal.SIGKILL)  # leave no server behind the failure
        proc.wait(timeout=60)
        log.close()
        raise AssertionError(
            f"caldoe serve did not answer in 60 s: {(tmp / 'serve.log').read_text()}"
        )
    yield url
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=60)
    log.close()
    text = (tmp / "serve.log").read_text()
    assert "GET / 200" in text and "Traceback" not in text  # the page's requests, logged
    assert "caldoe INFO started caldoe" in text and "caldoe INFO stopped (pid" in text


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    assert Path(CHROMIUM).exists(), (
        "Debian's chromium is not installed: apt-get install chromium (the README's test "
        "command does it)"
    )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser: Any, server: str) -> Iterator[Any]:
    """A fresh page whose requests outside loopback are blocked and listed in
    ``page.blocked``; a script error fails the test."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000}, accept_downloads=True)
    blocked: list[str] = []

    def gate(route: Any) -> None:
        host = urlparse(route.request.url).hostname
        if route.request.url.startswith(("data:", "blob:")) or host in ("127.0.0.1", "localhost"):
            route.continue_()
        else:
            blocked.append(route.request.url)
            route.abort()

    context.route("**/*", gate)
    pg = context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.blocked = blocked
    pg.base = server
    yield pg
    context.close()
    assert not errors, errors
    assert not blocked, f"the page reached outside loopback: {blocked}"


def shot(page: Any, name: str, *, full_page: bool = True) -> None:
    """A screenshot into the artifacts folder.  The docs pages are shot as the window shows
    them: ReDoc's whole page is tens of thousands of pixels tall, and rasterizing it took
    Chromium's GPU process 2 GB."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=full_page)


def open_study(page: Any, study: str) -> None:
    page.goto(f"{page.base}/")
    page.wait_for_selector("body[data-ready=true]", timeout=20_000)
    page.select_option("#study", study)


def answer_of(page: Any) -> dict[str, Any]:
    return json.loads(page.locator("#raw").text_content())  # type: ignore[no-any-return]


def centre(page: Any, selector: str) -> np.ndarray:
    box = page.locator(selector).bounding_box()
    return np.array([box["x"] + box["width"] / 2, box["y"] + box["height"] / 2])


def centres(page: Any, pattern: str, names: str) -> dict[str, np.ndarray]:
    """The screen centres of several elements, read in one go: the page may still lay out
    blocks above them (the plan's geometry comes from a worker), and a box read a moment
    later than another would be shifted against it."""
    boxes = page.evaluate(
        """([pattern, names]) => Object.fromEntries([...names].map(n => {
            const r = document.querySelector(pattern.replace("{}", n)).getBoundingClientRect();
            return [n, [r.x + r.width / 2, r.y + r.height / 2]];
        }))""",
        [pattern, names],
    )
    return {k: np.array(v) for k, v in boxes.items()}


def two_digits(x: float) -> str:
    return f"{float(f'{x:.2g}'):g}" if x >= 10 else f"{x:.2g}"


def test_precalibration_optimize_draws_the_optimum_to_scale(page: Any) -> None:
    open_study(page, "precalibration")
    page.click("#optimize")
    page.wait_for_selector("#plan svg [data-layer=optimal] circle[data-name=E]", timeout=90_000)
    a = answer_of(page)
    assert a["status"] == "optimal"
    shot(page, "precalibration-optimized")

    # the optimum's A..E on screen, against the set-up's own numbers (1 px at the scale)
    scale = float(page.locator("#plan svg").get_attribute("data-px-per-mm"))
    p = centres(page, "[data-layer=optimal] circle[data-name={}]", "ABCDE")
    s = a["setup"]
    ruler = (p["E"] - p["C"]) / np.linalg.norm(p["E"] - p["C"])
    normal = np.array([-ruler[1], ruler[0]])

    def off_ruler(q: np.ndarray) -> float:
        return abs(float((q - p["C"]) @ normal))

    drawn = {
        "L": np.linalg.norm(p["B"] - p["A"]),
        "R": np.linalg.norm(p["E"] - p["C"]),
        "r1": np.linalg.norm(p["D"] - p["C"]),
        "Y1": off_ruler(p["A"]),
        "Y2": off_ruler(p["B"]),
        "X1": float((p["A"] - p["C"]) @ ruler),  # C lies X1 before A's foot on the ruler
    }
    for name, px in drawn.items():
        assert abs(px - s[name] * scale) <= 1.0, (name, px, s[name] * scale)
    # D on the ruler, and the request's own set-up drawn beside it
    assert off_ruler(p["D"]) <= 1.0
    assert page.locator("[data-layer=initial] circle[data-name=A]").count() == 1

    # gamma1's worst case in arc-seconds (two digits), its value 0 by geometry
    row = page.locator("#estimates tr[data-estimate=gamma1]")
    worst = row.locator("td[data-measure=worst_case]").text_content()
    assert worst.startswith(two_digits(a["estimates"]["gamma1"]["worst_case"] * 3600) + "″")
    assert row.locator("td[data-measure=value]").text_content() == "0"
    # one bar per reading in each estimate's budget
    readings = [o["name"] for o in a["observations"]]
    for name in a["estimates"]:
        bars = page.locator(f".budget-estimate[data-estimate={name}] .bar")
        assert bars.count() == len(readings)
        assert sorted(bars.evaluate_all("b => b.map(x => x.dataset.observation)")) == sorted(
            readings
        )
    # the active constraints in words, with what relaxing each would buy
    items = page.locator("#constraints li")
    assert items.count() == len(a["active_constraints"])
    focus = page.locator("#constraints li[data-constraint=focus_Y1]").text_content()
    m = next(c for c in a["active_constraints"] if c["name"] == "focus_Y1")["multiplier"]
    assert f"1 mm closer focus lowers the objective by {float(f'{m:.3g}'):g}" in focus


def test_a_point_analysis_draws_its_ellipse_and_histogram(page: Any) -> None:
    open_study(page, "point")
    page.check("[data-include=precalibration]")
    page.check("[data-include=monte_carlo]")
    page.fill("[data-path='monte_carlo.samples']", "5000")
    page.click("#analyze")
    page.wait_for_selector("svg[data-plane=X-Y] ellipse", timeout=60_000)
    page.wait_for_selector("svg[data-histogram=X] rect", state="attached")
    shot(page, "point-analysis")
    a = answer_of(page)
    ell = a["ellipsoid"]
    # the drawn X-Y ellipse is the ellipsoid's projection: the block of sum r^2 a a^T
    shape = sum(r**2 * np.outer(v, v) for r, v in zip(ell["radii"], np.array(ell["axes"])))
    semi = np.sqrt(np.linalg.eigvalsh(shape[:2, :2]))[::-1]
    svg = page.locator("svg[data-plane=X-Y]")
    scale = float(svg.get_attribute("data-px-per-unit"))
    drawn = svg.locator("ellipse[data-method=chi_square]")
    rx, ry = (float(drawn.get_attribute(k)) for k in ("rx", "ry"))
    assert abs(rx - semi[0] * scale) <= 1.0 and abs(ry - semi[1] * scale) <= 1.0
    # the histogram holds the draws, against the first-order normal
    counts = page.locator("svg[data-histogram=X] rect[data-count]").evaluate_all(
        "r => r.map(x => Number(x.dataset.count))"
    )
    assert counts == a["monte_carlo"]["histogram"]["X"]["counts"] and sum(counts) > 4900
    assert page.locator("svg[data-histogram=X] polyline.normal").count() == 1
    # the plan: the baseline's theodolites and the triangulated target
    assert page.locator("[data-layer=setup] circle[data-kind=target]").count() == 1


def test_an_uploaded_batch_reaches_done_and_its_results_download(page: Any, tmp_path: Path) -> None:
    open_study(page, "precalibration")
    assert not page.locator("#batch-progress").is_visible()  # no bar before a batch
    page.set_input_files("#batch-file", str(EXAMPLES / "batch.json"))
    page.wait_for_selector("#batch-download:not([hidden])", timeout=120_000)
    assert page.locator("#batch-progress").get_attribute("data-status") == "done"
    shot(page, "batch-done")
    with page.expect_download() as info:
        page.click("#batch-download")
    saved = tmp_path / "results.jsonl"
    info.value.save_as(saved)
    lines = [json.loads(x) for x in saved.read_text().splitlines()]
    items = json.loads((EXAMPLES / "batch.json").read_text())["requests"]
    assert sorted(x["index"] for x in lines) == list(range(len(items)))
    assert {x["id"] for x in lines} == {i.get("id") for i in items}


def test_a_bad_value_shows_its_fields_message(page: Any) -> None:
    open_study(page, "precalibration")
    page.fill("[data-path=coverage]", "1.5")
    page.click("#analyze")
    slot = page.locator("[data-error-for=coverage]")
    slot.wait_for(state="visible", timeout=20_000)
    assert "must be < 1, got 1.5" in slot.text_content()
    assert "invalid" in (page.locator("[data-path=coverage]").get_attribute("class") or "")
    shot(page, "bad-value")
    # a rule between fields, beside the field it names
    page.fill("[data-path=coverage]", "0.95")
    page.fill("[data-path='setup.r1']", "2000")  # beyond R = 1850: D must lie inside CE
    page.click("#analyze")
    slot = page.locator("[data-error-for='setup.r1']")
    slot.wait_for(state="visible", timeout=20_000)
    assert "smaller than R" in slot.text_content()
    assert page.locator("[data-error-for=coverage]").text_content() == ""
    # a point request with neither source names both fields beside them
    open_study(page, "point")
    page.click("#analyze")
    for field in ("baseline", "precalibration"):
        slot = page.locator(f"[data-error-for={field}]")
        slot.wait_for(state="visible", timeout=20_000)
        assert "exactly one of 'baseline' or 'precalibration'" in slot.text_content()
    shot(page, "point-without-baseline")


def test_a_sweep_draws_its_curves(page: Any) -> None:
    open_study(page, "precalibration")
    page.check("[data-include=sweep]")
    page.fill("[data-path='sweep.axes']", '[{"name": "L", "start": 1000, "stop": 2500, "num": 7}]')
    page.click("#sweep")
    page.wait_for_selector("#sweep-figure svg", timeout=30_000)
    a = answer_of(page)
    assert [p["values"]["L"] for p in a["points"]] == [1000, 1250, 1500, 1750, 2000, 2250, 2500]
    shot(page, "sweep")


def test_the_docs_work_offline(page: Any, server: str) -> None:
    operations = [
        (path, method)
        for path, ops in httpx.get(f"{server}/openapi.json").json()["paths"].items()
        for method in ops
    ]
    page.goto(f"{server}/docs")
    page.wait_for_selector(".opblock", timeout=30_000)
    assert page.locator(".opblock").count() == len(operations)
    shot(page, "docs", full_page=False)
    page.goto(f"{server}/redoc")
    page.wait_for_selector("[data-section-id^='operation/']", state="attached", timeout=30_000)
    assert page.locator("[data-section-id^='operation/']").count() == len(operations)
    shot(page, "redoc", full_page=False)


def test_the_page_and_docs_name_no_outside_asset(server: str) -> None:
    """The served HTML and scripts reference only the app's own paths."""
    for path in ("/", "/docs", "/redoc", "/static/app.js", "/static/app.css"):
        text = httpx.get(f"{server}{path}").text
        for scheme in ("http://", "https://", "//cdn", "googleapis"):
            hits = [
                line
                for line in text.splitlines()
                if scheme in line and "www.w3.org/2000/svg" not in line
            ]
            assert not hits, (path, hits[:3])
