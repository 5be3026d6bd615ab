"""The written maps and report.html are single files that render with no network.

The browser test runs docs/check_offline_maps.py (headless Chromium, network off) and is
skipped where no Chromium is installed.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from types import ModuleType
from typing import Any

import folium
import pandas as pd
import pytest
from folium.plugins import Fullscreen

from microtransit.base.offline import LEAFLET_VERSION, linked_resources, new_map, render
from microtransit.config import Scenario
from microtransit.report import write_tracks_map
from microtransit.report.html import _map_html, _page
from microtransit.zone import Zone, grid_zone
from microtransit.zone.maps import write_zone_map

#: Set by .ci/run, which installs Chromium: the browser tests must run, not skip.
BROWSER_REQUIRED = "MICROTRANSIT_BROWSER_REQUIRED"
CHECKER = Path(__file__).resolve().parents[2] / "docs" / "check_offline_maps.py"


def _checker() -> ModuleType:
    spec = importlib.util.spec_from_file_location("check_offline_maps", CHECKER)
    assert spec is not None
    assert spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_linked_resources_are_what_a_browser_fetches() -> None:
    page = (
        '<script src="https://cdn.example/leaflet.js"></script>'
        "<link rel='stylesheet' href='//cdn.example/x.css'>"
        '<img alt="" src="figures/a.png">'
        "<style>@import 'https://fonts.example/f.css'; .a{background:url(data:image/png;base64,"
        "AAAA)} .b{src:url('https://fonts.example/f.woff')} .c{behavior:url(#default#VML)}</style>"
        '<a href="https://www.openstreetmap.org/copyright">OSM</a>'  # a link is not fetched
        '<script>var t = "https://tile.example/{z}/{x}/{y}.png"; var s = "<img src=x>";</script>'
        # a srcdoc page is a page of its own, checked as one
        '<iframe srcdoc="&lt;script src=&quot;https://in.example/a.js&quot;&gt;&lt;/script&gt;'
        '&lt;a href=&quot;https://in.example&quot;&gt;"></iframe>'
    )
    assert linked_resources(page) == [
        "https://cdn.example/leaflet.js", "//cdn.example/x.css", "figures/a.png",
        "https://fonts.example/f.css", "https://fonts.example/f.woff", "https://in.example/a.js"]


def test_render_inlines_leaflet_and_refuses_a_cdn_link() -> None:
    m = new_map(location=[33.7, -84.3], tiles=False)
    folium.CircleMarker([33.7, -84.3], radius=3).add_to(m)
    page = render(m)
    assert linked_resources(page) == []
    assert f't.version="{LEAFLET_VERSION}"' in page  # the vendored build itself
    assert "sourceMappingURL" not in page
    assert "url(images/" not in page
    assert "url(data:image/png;base64," in page
    assert "openstreetmap" not in page.lower()
    Fullscreen().add_to(m)  # a plugin that brings its own CDN script
    with pytest.raises(RuntimeError, match="external resources"):
        render(m)


def _grid_run(tmp_path: Path) -> tuple[Zone, Path]:
    """A 3 x 3 grid (1200 m blocks, 2 min each) and three hand-made legs.

    Vehicle 0 drives s0 -> s8 from 08:00 (path s0 s3 s6 s7 s8, at s6 at 08:04, at s8 at
    08:08) and relocates s8 -> s2 from 10:00 (via s5 at 10:02); vehicle 1 drives s4 -> s6
    from 08:10 to 08:14.
    """
    zone = grid_zone(3, 3, spacing_m=1200.0, speed_mps=10.0, idle_stops=(4,))
    rows = [(0, 8 * 3600, 8 * 3600 + 480, 0, 8, "service"),
            (1, 8 * 3600 + 600, 8 * 3600 + 840, 4, 6, "service"),
            (0, 10 * 3600, 10 * 3600 + 240, 8, 2, "relocate")]
    legs = pd.DataFrame([{
        "vehicle_id": v, "t_depart": float(t0), "t_arrive": float(t1),
        "from_stop": zone.stop_id[a], "to_stop": zone.stop_id[b], "target_stop": zone.stop_id[b],
        "from_lat": zone.stop_lat[a], "from_lon": zone.stop_lon[a],
        "to_lat": zone.stop_lat[b], "to_lon": zone.stop_lon[b],
        "onboard_requests": int(kind == "service"), "kind": kind,
    } for v, t0, t1, a, b, kind in rows])
    run = tmp_path / "run"
    run.mkdir()
    legs.to_parquet(run / "legs.parquet")
    # the run's day labels the slider (a run from a request file has none to show)
    (run / "config.toml").write_text(Scenario(day="2022-08-31").to_toml())
    return zone, run


def test_written_maps_are_self_contained(tmp_path: Path) -> None:
    zone, run = _grid_run(tmp_path)
    for page in (write_tracks_map(run, tmp_path / "tracks.html", zone=zone).read_text(),
                 write_zone_map(zone, tmp_path / "zone.html").read_text()):
        assert linked_resources(page) == []
        assert "<script src" not in page
        assert "<link" not in page
        # the tiles are an overlay one can switch off; their URL only sits in the script
        assert "https://tile.openstreetmap.org/{z}/{x}/{y}.png" in page
    no_tiles = write_zone_map(zone, tmp_path / "zone-no-tiles.html", tiles=False).read_text()
    assert "tile.openstreetmap" not in no_tiles
    # report.html embeds the map's page (its self-containment on a real report is checked
    # in test_report.py)
    page = _page("t", [_map_html("run", tmp_path / "tracks.html", "straight")])
    assert linked_resources(page) == []
    assert page.count(" srcdoc=") == 1


@pytest.fixture(scope="module")
def checker() -> ModuleType:
    mod = _checker()
    if mod.find_browser() is None:
        if os.environ.get(BROWSER_REQUIRED):  # CI installs one: a skip there is a failure
            pytest.fail(f"no Chromium installed, and ${BROWSER_REQUIRED} is set")
        pytest.skip("no Chromium installed (apt-get install chromium)")
    return mod


def _where(at: dict[str, Any]) -> list[list[int]]:
    """For each vehicle dot, the stops whose drawn centre is within a pixel of it."""
    return [[i for i, s in enumerate(at["stops"]) if abs(s[0] - x) <= 1 and abs(s[1] - y) <= 1]
            for x, y in at["vehicles"]]


def test_tracks_map_draws_offline_in_a_browser(checker: ModuleType, tmp_path: Path) -> None:
    zone, run = _grid_run(tmp_path)
    out = write_tracks_map(run, tmp_path / "tracks.html", zone=zone)
    (m,) = checker.inspect(out, at=["08:04", "08:20", "10:02"])
    assert checker.problems([m], leaflet=LEAFLET_VERSION) == []
    assert m["roads"] == 1  # one class of street: one multi-line
    assert len(m["stops"]) == zone.n_stops == 9
    assert m["day"] == 3
    by_time = {a["time"]: a for a in m["at"]}
    assert by_time["08:04"]["label"] == "2022-08-31 08:04"
    # trails of the last 30 minutes; the vehicles' dots sit where the legs put them
    assert by_time["08:04"]["now"] == 1  # vehicle 0 on its way, vehicle 1 not yet left
    assert _where(by_time["08:04"]) == [[6], [4]]
    assert by_time["08:20"]["now"] == 2
    assert _where(by_time["08:20"]) == [[8], [6]]
    assert by_time["10:02"]["now"] == 1  # only the relocation
    assert _where(by_time["10:02"]) == [[5], [6]]


def test_report_map_and_zone_map_draw_offline_in_a_browser(checker: ModuleType,
                                                           tmp_path: Path) -> None:
    zone, run = _grid_run(tmp_path)
    tracks = write_tracks_map(run, tmp_path / "map.html", zone=zone)
    report = tmp_path / "report.html"  # the report's page and map section, as build_report
    report.write_text(_page("t", [_map_html("run", tracks, "along their road paths")]))
    (m,) = checker.inspect(report, at=["08:20"])  # the map inside report.html's iframe
    assert checker.problems([m], leaflet=LEAFLET_VERSION) == []
    assert m["day"] == 3
    assert m["at"][0]["now"] == 2
    assert _where(m["at"][0]) == [[8], [6]]
    (z,) = checker.inspect(write_zone_map(zone, tmp_path / "zone.html"))
    assert checker.problems([z], leaflet=LEAFLET_VERSION) == []
    assert len(z["stops"]) == 9
    assert z["roads"] == 1
    # the check sees what the issue saw: folium's own page, Leaflet from a CDN, stays blank
    plain = folium.Map(location=[33.7, -84.3], tiles=None)
    folium.CircleMarker([33.7, -84.3], radius=3).add_to(plain)
    plain.save(tmp_path / "cdn.html")
    assert checker.problems(checker.inspect(tmp_path / "cdn.html")) == [
        "no Leaflet map in the file"]
