"""The operator console in a real browser: headless Chromium (Debian's), driven by
Playwright through its executable path, against a served day on loopback; skipped where no
Chromium is installed (a failure where .ci/run says one must be)."""

from __future__ import annotations

import os
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import uvicorn

from microtransit.service import Service, Store, create_app, sqlite_url
from microtransit.zone import grid_zone

from .conftest import T0, grid_scenario

BROWSER_REQUIRED = "MICROTRANSIT_BROWSER_REQUIRED"
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--disable-default-apps"]


def chromium() -> str:
    """The system's Chromium, or a skip (a failure under .ci/run)."""
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get(BROWSER_REQUIRED):
        pytest.fail(f"no Chromium installed, and ${BROWSER_REQUIRED} is set")
    pytest.skip("no Chromium installed (apt-get install chromium)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[str, Service, str]]:
    """A grid-zone service on 127.0.0.1 with a few minutes of a day played, its URL and an
    operator token."""
    svc = Service(grid_zone(4, 4, idle_stops=(0, 15)), grid_scenario(fleet=3),
                  Store(sqlite_url(tmp_path / "svc")))
    app = create_app(svc)
    _, token = app.state.tokens.add("operator")
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    h = {"Authorization": f"Bearer {token}"}
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            if httpx.get(url + "/v1/health", timeout=1).status_code == 200:
                break
        except httpx.HTTPError:
            time.sleep(0.1)
    # two rides early (on board or done by now), then six booked at 06:05 of which the
    # shuttles have taken some at 06:05:30 and not yet the others
    rides = [(1, 14, T0 + 60), (12, 3, T0 + 90)] + [
        (p, d, T0 + 300) for p, d in ((2, 13), (7, 8), (11, 4), (14, 1), (9, 6), (5, 10))]
    for k, (p, d, t) in enumerate(rides):
        assert httpx.post(url + "/v1/clock/advance", json={"to": t}, headers=h).status_code == 200
        r = httpx.post(url + "/v1/requests", headers={**h, "Idempotency-Key": f"k{k}"},
                       json={"pickup": {"stop": f"s{p}"}, "dropoff": {"stop": f"s{d}"},
                             "t_request": t})
        assert r.status_code == 201, r.text
    assert httpx.post(url + "/v1/clock/advance", json={"to": T0 + 330},
                      headers=h).status_code == 200
    yield url, svc, token
    server.should_exit = True
    thread.join(timeout=10)
    svc.store.close()


def _shown(page: Any, selector: str) -> int:
    """How many of ``selector`` Leaflet drew with a size (a real SVG path on screen)."""
    return int(page.evaluate("""sel => Array.from(document.querySelectorAll(sel)).filter(
        e => { const b = e.getBoundingClientRect(); return b.width + b.height > 0; }).length""",
                             selector))


def test_console_draws_the_vehicles_and_the_open_requests(served, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = chromium()
    from playwright.sync_api import sync_playwright

    url, svc, token = served
    state = httpx.get(url + "/console/state.json",
                      headers={"Authorization": f"Bearer {token}"}).json()
    assert state["requests"], "the played minutes leave open requests to draw"
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=path, args=CHROMIUM_FLAGS)
        try:
            context = browser.new_context(viewport={"width": 1100, "height": 700})
            page = context.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("response", lambda r: errors.append(f"{r.status} {r.url}"))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.goto(url + "/console")  # no token yet: the login form
            page.fill("input[name=token]", token)
            page.click("button")
            try:
                page.wait_for_selector("body[data-updated]", state="attached", timeout=20_000)
            except Exception:
                raise AssertionError(f"the page did not draw: {errors} {page.url}") from None
            assert page.evaluate("document.body.dataset.updated") == f"{svc.now:g}"
            assert _shown(page, "path.mt-vehicle") == svc.scenario.fleet == 3
            assert _shown(page, "path.mt-request") == len(state["requests"])
            assert _shown(page, "path.mt-stop") == svc.zone.n_stops
            assert _shown(page, "path.mt-area") == 1
            rows = page.locator("#requests tbody tr").count()
            assert rows == len(state["requests"])
            assert page.locator("#clock").inner_text() == state["clock"]
            # "updated" tells the service's clock, not the browser's
            status = page.locator("#status").inner_text()
            assert status.startswith(f"updated at {state['clock']} (virtual clock; server "
                                     "time "), status
            busy = sum(v["status"] == "busy" for v in state["vehicles"])
            assert f"{busy} / 3" in page.locator("#kpis").inner_text()
            page.screenshot(path=str(tmp_path / "console.png"))
            # the console follows the day: the clock moves, the page redraws
            h = {"Authorization": f"Bearer {token}"}
            httpx.post(url + "/v1/clock/advance", json={"to": svc.now + 120}, headers=h)
            page.wait_for_function(f"document.body.dataset.updated === '{svc.now:g}'",
                                   timeout=20_000)
        finally:
            browser.close()
    assert (tmp_path / "console.png").stat().st_size > 10_000
