"""Make docs/figures/console_belvedere.png: the operator console on a served Belvedere day.

Run from the repository root: ``python docs/make_console_screenshot.py [--at 09:00]``.
It serves the Belvedere base day at 3x ridership (4 shuttles, SFL II, virtual clock, a temporary store) on
127.0.0.1, books the day's requests through the API as the clock reaches each one, up to
the first one after ``--at`` that leaves ``--open`` rides waiting, then opens ``/console`` in headless Chromium (Debian's, through Playwright) with
an operator token and saves the page as it draws it. It prints what the page shows.
"""

from __future__ import annotations

import argparse
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

import httpx
import uvicorn

from microtransit.config import Scenario
from microtransit.demand import load_demand
from microtransit.service import Service, Store, create_app, sqlite_url
from microtransit.zone import load_zone

FIG = Path(__file__).resolve().parent / "figures" / "console_belvedere.png"
FLAGS = ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-default-apps"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--at", default="08:00", help="the clock from which the picture may be "
                    "taken: the first booking after it that leaves --open rides open")
    ap.add_argument("--open", type=int, default=4)
    ap.add_argument("--out", type=Path, default=FIG)
    args = ap.parse_args()
    h, m = (int(x) for x in args.at.split(":"))
    t_end = h * 3600.0 + m * 60.0
    zone = load_zone("belvedere")
    scenario = Scenario(zone="belvedere", fleet=4, sfl="II")
    demand = load_demand(zone, ridership=3)
    with tempfile.TemporaryDirectory() as tmp:
        svc = Service(zone, scenario, Store(sqlite_url(tmp)))
        app = create_app(svc)
        _, token = app.state.tokens.add("operator", label="screenshot")
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                               log_level="warning"))
        threading.Thread(target=server.run, daemon=True).start()
        url = f"http://127.0.0.1:{port}"
        auth = {"Authorization": f"Bearer {token}"}
        while True:
            try:
                if httpx.get(url + "/v1/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        booked = 0
        for k in sorted(range(len(demand.t_request)), key=lambda i: demand.t_request[i]):
            t = float(demand.t_request[k])
            httpx.post(url + "/v1/clock/advance", json={"to": t}, headers=auth, timeout=120)
            r = httpx.post(url + "/v1/requests", headers=auth, timeout=60, json={
                "pickup": {"stop": zone.stop_id[int(demand.pickup[k])]},
                "dropoff": {"stop": zone.stop_id[int(demand.dropoff[k])]},
                "passengers": int(demand.passengers[k]), "t_request": t})
            booked += r.status_code == 201
            state = httpx.get(url + "/console/state.json", headers=auth).json()
            if t >= t_end and len(state["requests"]) >= args.open:
                break
        from playwright.sync_api import sync_playwright

        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=shutil.which("chromium"), args=FLAGS)
            page = browser.new_page(viewport={"width": 1280, "height": 760})
            page.goto(url + "/console")
            page.fill("input[name=token]", token)
            page.click("button")
            page.wait_for_selector("body[data-updated]", state="attached", timeout=30_000)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(args.out))
            browser.close()
        server.should_exit = True
        svc.store.close()
    print(f"{args.out}: {args.at}, {booked} rides booked, {len(state['vehicles'])} vehicles, "
          f"{len(state['requests'])} open requests drawn, KPIs {state['kpis']}")


if __name__ == "__main__":
    main()
