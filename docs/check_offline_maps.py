"""Check that microtransit's HTML maps render with the network off, in headless Chromium.

Run from the repository root::

    python docs/check_offline_maps.py sweeps/paper/report/report.html zone-map.html
    python docs/check_offline_maps.py sweeps/paper/report/map.html --at 08:20 --at 10:01
    python docs/check_offline_maps.py sweeps/paper/report/report.html --at 09:30 \\
        --screenshot /tmp/report-map.png        # the report's map, as a person sees it

Each file is loaded (with the maps it embeds: report.html holds its map in an
``<iframe srcdoc>``) by Chromium with no network: in a fresh network namespace
(``unshare -n``) when this runs as root, and always through a dead proxy
(``--proxy-server=127.0.0.1:9``), so a CDN script or a tile cannot load. A small page
beside a copy of nothing (a temporary directory) frames the file, waits for it, moves each
tracks map's time slider to every ``--at`` time and reads the DOM of every map: Leaflet's
version, and the SVG paths Leaflet actually drew (a non-empty bounding box) of the roads
(``mt-road``), stops (``mt-stop``), the whole-day tracks (``mt-day``), the slider's trails
(``mt-now``) and the vehicle dots (``mt-vehicle``), with the stops again at each time
(the dots' and stops' centres are screen pixels, to compare); see
src/microtransit/report/maps.py and src/microtransit/zone/maps.py. The result is printed
as JSON. The check fails (exit 1) when a file has no map, a map has no Leaflet or draws
nothing, a tracks map draws no track of the whole day, or (with ``--at``) no trail or no
vehicle dot at a time, or a time outside the slider's range. Exit 2: no
Chromium (``apt-get install chromium``) or a file that does not exist. Used by
tests/report/test_offline.py (skipped there without Chromium).
"""

from __future__ import annotations

import argparse
import html
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "chrome")
DEAD_PROXY = ("--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>")
_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
          "--disable-background-networking", "--disable-component-update",
          "--disable-default-apps", "--disable-sync", "--hide-scrollbars",
          "--allow-file-access-from-files",  # the frame page reads the framed file's DOM
          "--virtual-time-budget=10000", *DEAD_PROXY)

# Runs in the frame page: finds every document (the file's and its iframes'), sets the
# sliders, and reads what Leaflet drew.
_PROBE = r"""
var AT = %(at)s;
function docsOf(doc, out) {
  out.push(doc);
  doc.querySelectorAll("iframe").forEach(function (f) {
    try { if (f.contentDocument) docsOf(f.contentDocument, out); } catch (e) {}
  });
  return out;
}
function drawn(doc, sel) {
  return Array.prototype.filter.call(doc.querySelectorAll(sel), function (p) {
    var b = p.getBoundingClientRect(); return b.width + b.height > 0;
  });
}
function centres(els) {
  return els.map(function (p) {
    var b = p.getBoundingClientRect();
    return [Math.round(10 * (b.left + b.width / 2)) / 10,
            Math.round(10 * (b.top + b.height / 2)) / 10];
  });
}
function hhmm(s) { return /^(\d\d?):(\d\d)$/.exec(s); }
function probe() {
  var out = [];
  docsOf(document.getElementById("f").contentDocument, []).forEach(function (doc) {
    if (!doc.querySelector(".leaflet-container")) return;
    var L = doc.defaultView.L, slider = doc.querySelector("#mt-slider input");
    var m = {leaflet: L ? L.version : null,
             paths: drawn(doc, ".leaflet-overlay-pane path").length,
             roads: drawn(doc, "path.mt-road").length,
             stops: centres(drawn(doc, "path.mt-stop")),
             day: drawn(doc, "path.mt-day").length,
             slider: !!slider, at: []};
    if (slider) {
      AT.forEach(function (t) {
        var h = hhmm(t);
        slider.value = 3600 * h[1] + 60 * h[2];
        slider.dispatchEvent(new Event("input"));
        m.at.push({time: t, label: doc.querySelector("#mt-slider span").textContent,
                   now: drawn(doc, "path.mt-now").length,
                   vehicles: centres(drawn(doc, "path.mt-vehicle")),
                   stops: centres(drawn(doc, "path.mt-stop"))});
      });
    }
    out.push(m);
  });
  document.getElementById("result").textContent = JSON.stringify(out);
}
function show() {  // for a screenshot: the first map on screen, its slider at AT[0]
  var docs = docsOf(document.getElementById("f").contentDocument, []);
  for (var i = 0; i < docs.length; i++) {
    var doc = docs[i];
    if (!doc.querySelector(".leaflet-container")) continue;
    var slider = doc.querySelector("#mt-slider input"), h = AT.length ? hhmm(AT[0]) : null;
    if (slider && h) {
      slider.value = 3600 * h[1] + 60 * h[2];
      slider.dispatchEvent(new Event("input"));
    }
    if (doc.defaultView.frameElement && doc.defaultView.frameElement.id !== "f") {
      doc.defaultView.frameElement.scrollIntoView();
    }
    return;
  }
}
function settled(then) {  // after Leaflet's zoom animations (fitBounds animates) are over
  var start = Date.now();
  (function wait() {
    var busy = docsOf(document.getElementById("f").contentDocument, []).some(function (d) {
      return d.querySelector(".leaflet-zoom-anim");
    });
    if ((busy || Date.now() - start < 500) && Date.now() - start < 5000) setTimeout(wait, 100);
    else then();
  })();
}
window.onload = function () { settled(%(action)s); };
"""


def find_browser() -> str | None:
    """The path of a Chromium-like browser, or None."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    return None


def _no_network_prefix() -> list[str]:
    """``unshare -n``: the browser gets a network namespace with no interface up (root
    only); empty where that is not possible (the dead proxy still applies)."""
    unshare = shutil.which("unshare")
    if unshare is None or not hasattr(os, "geteuid") or os.geteuid() != 0:
        return []
    ok = subprocess.run([unshare, "-n", "true"], capture_output=True, check=False)
    return [unshare, "-n"] if ok.returncode == 0 else []


def _frame_page(file: Path, at: list[str], action: str, size: tuple[int, int]) -> str:
    w, h = size
    script = _PROBE % {"at": json.dumps(at), "action": action}
    return ("<!DOCTYPE html><html><head><meta charset='utf-8'><style>"
            "html,body{margin:0;padding:0;overflow:hidden}</style></head><body>"
            f"<iframe id='f' src='{html.escape(file.resolve().as_uri())}' "
            f"style='width:{w}px;height:{h}px;border:0;display:block'></iframe>"
            f"<pre id='result'></pre><script>{script}</script></body></html>")


def _run(args: list[str], timeout_s: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*_no_network_prefix(), *args], capture_output=True, text=True,
                          timeout=timeout_s, check=False)


def _check_times(at: list[str]) -> None:
    for t in at:
        m = re.fullmatch(r"(\d\d?):(\d\d)", t)
        if m is None or int(m.group(1)) > 47 or int(m.group(2)) > 59:
            raise ValueError(f"--at takes HH:MM, not {t!r}")


def inspect(file: str | Path, *, at: list[str] | None = None, browser: str | None = None,
            size: tuple[int, int] = (1200, 900), timeout_s: float = 60.0) -> list[dict[str, Any]]:
    """What the maps in ``file`` draw offline: one dict per map document (see the module doc)."""
    at = list(at or [])
    _check_times(at)
    browser = browser or find_browser()
    if browser is None:
        raise FileNotFoundError("no Chromium found (apt-get install chromium)")
    file = Path(file)
    if not file.is_file():
        raise FileNotFoundError(f"no such file: {file}")
    with tempfile.TemporaryDirectory() as tmp:
        frame = Path(tmp) / "frame.html"
        frame.write_text(_frame_page(file, at, "probe", size), encoding="utf-8")
        done = _run([browser, *_FLAGS, f"--user-data-dir={tmp}/profile",
                     f"--window-size={size[0]},{size[1]}", "--dump-dom", frame.as_uri()],
                    timeout_s)
    m = re.search(r"<pre id=\"result\">(.*?)</pre>", done.stdout, re.DOTALL)
    if m is None or not m.group(1).strip():
        raise RuntimeError(f"the browser gave no result (exit {done.returncode}): "
                           f"{done.stderr.strip()[-500:]}")
    result: list[dict[str, Any]] = json.loads(html.unescape(m.group(1)))
    return result


def screenshot(file: str | Path, out: str | Path, *, at: list[str] | None = None,
               browser: str | None = None, size: tuple[int, int] = (1200, 900),
               timeout_s: float = 60.0) -> Path:
    """A PNG of ``file`` as shown offline, scrolled to its first map (slider at ``at[0]``)."""
    at = list(at or [])
    _check_times(at)
    browser = browser or find_browser()
    if browser is None:
        raise FileNotFoundError("no Chromium found (apt-get install chromium)")
    out = Path(out).resolve()
    with tempfile.TemporaryDirectory() as tmp:
        frame = Path(tmp) / "frame.html"
        frame.write_text(_frame_page(Path(file), at, "show", size), encoding="utf-8")
        done = _run([browser, *_FLAGS, f"--user-data-dir={tmp}/profile",
                     f"--window-size={size[0]},{size[1]}", f"--screenshot={out}",
                     frame.as_uri()], timeout_s)
    if not out.is_file():
        raise RuntimeError(f"no screenshot (exit {done.returncode}): {done.stderr[-500:]}")
    return out


def problems(maps: list[dict[str, Any]], *, leaflet: str | None = None) -> list[str]:
    """What is wrong with the maps :func:`inspect` found (empty when all rendered)."""
    if not maps:
        return ["no Leaflet map in the file"]
    out = []
    for i, m in enumerate(maps):
        name = f"map {i + 1}"
        if m["leaflet"] is None:
            out.append(f"{name}: Leaflet did not load")
            continue
        if leaflet is not None and m["leaflet"] != leaflet:
            out.append(f"{name}: Leaflet {m['leaflet']}, expected {leaflet}")
        if m["paths"] == 0:
            out.append(f"{name}: nothing drawn")
        if m["slider"] and m["day"] == 0:
            out.append(f"{name}: no track of the whole day drawn")
        for a in m["at"]:
            hh, mm = a["time"].split(":")
            if not a["label"].endswith(f"{int(hh):02d}:{mm}"):
                out.append(f"{name}: {a['time']} is outside the slider (it shows {a['label']})")
            elif a["now"] == 0 or not a["vehicles"]:
                out.append(f"{name}: at {a['time']}, {a['now']} trails and "
                           f"{len(a['vehicles'])} vehicle dots drawn")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("files", nargs="+", type=Path, help="HTML files (report.html, maps)")
    ap.add_argument("--at", action="append", default=[], metavar="HH:MM",
                    help="move each tracks map's time slider here and check it (repeatable)")
    ap.add_argument("--screenshot", type=Path, help="PNG of the first file's first map")
    ap.add_argument("--leaflet", default=None, help="expected Leaflet version")
    args = ap.parse_args(argv)
    if find_browser() is None:
        print("no Chromium found (apt-get install chromium)", file=sys.stderr)
        return 2
    missing = [str(f) for f in args.files if not f.is_file()]
    if missing:
        print(f"no such file: {', '.join(missing)}", file=sys.stderr)
        return 2
    failed = False
    for f in args.files:
        maps = inspect(f, at=args.at)
        bad = problems(maps, leaflet=args.leaflet)
        print(json.dumps({"file": str(f), "ok": not bad, "problems": bad, "maps": maps}))
        failed |= bool(bad)
    if args.screenshot is not None:
        print(f"screenshot: {screenshot(args.files[0], args.screenshot, at=args.at)}",
              file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
