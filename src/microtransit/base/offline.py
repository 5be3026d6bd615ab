"""Self-contained HTML maps: Leaflet inlined from the vendored copy, nothing from a CDN.

folium links Leaflet, jQuery, Bootstrap, Font Awesome and awesome-markers from CDNs, so
on a closed network (an agency's, or CI's) its maps show only their legends. Ours use
Leaflet alone (vector layers, circle markers, the layer control, our own time slider), so
:func:`new_map` drops folium's links and :func:`render` inlines the pinned copy in
``microtransit/vendor/leaflet`` (its README gives version, source, licence and hashes).
Tiles stay optional: every map draws the zone's own roads, so it reads without them
(docs/experiments.md, "The report"; docs/zones.md).
"""

from __future__ import annotations

import base64
import html
import re
from functools import cache
from importlib.resources import files
from typing import Any

LEAFLET_VERSION = "1.9.4"
TILES_NAME = "OpenStreetMap tiles (need network)"

# What a browser fetches as it loads the page: a resource tag's URL attribute, a CSS
# url() or @import. Links (<a href>: attributions) and text (a tile layer's URL template
# inside a script) are not fetched when the page loads and are not matched.
_RESOURCE = re.compile(
    r"""<(?:script|link|img|iframe|frame|source|embed|object|audio|video|track|input)\b"""
    r"""[^>]*?\b(?:src|href|data|poster)\s*=\s*["']?([^"'\s>]+)"""
    r"""|url\(\s*["']?([^"')\s]+)|@import\s+["']?([^"';\s]+)""",
    re.IGNORECASE,
)
_INSIDE = ("data:", "about:", "blob:", "#")
# An inline script's body is code: what it builds at run time (tile requests) is not matched.
_SCRIPT_BODY = re.compile(r"(<script\b[^>]*>).*?(</script\s*>)", re.IGNORECASE | re.DOTALL)
# An <iframe srcdoc> holds a page of its own (report.html's map): checked as one.
_SRCDOC = re.compile(r"""\bsrcdoc\s*=\s*(?:"([^"]*)"|'([^']*)')""", re.IGNORECASE)


def _vendor(name: str) -> bytes:
    return (files("microtransit") / "vendor" / "leaflet" / name).read_bytes()


@cache
def leaflet_js() -> str:
    """The vendored ``leaflet.js``, without its source-map comment (no ``.map`` ships)."""
    js = _vendor("leaflet.js").decode("utf-8")
    return re.sub(r"\n//# sourceMappingURL=\S+\s*$", "\n", js)


@cache
def leaflet_css() -> str:
    """The vendored ``leaflet.css`` with its images as ``data:`` URIs."""
    css = _vendor("leaflet.css").decode("utf-8")

    def inline(m: re.Match[str]) -> str:
        data = base64.b64encode(_vendor(f"images/{m.group(1)}")).decode("ascii")
        return f"url(data:image/png;base64,{data})"

    return re.sub(r"url\(images/([\w.-]+\.png)\)", inline, css)


def new_map(*, tiles: bool = True, **kwargs: Any) -> Any:
    """A ``folium.Map`` that links nothing: render it with :func:`render`.

    ``tiles`` adds the OpenStreetMap tile layer as an overlay one can switch off; offline
    its tiles stay blank and the map's own vector layers carry it. Other keywords go to
    ``folium.Map``.
    """
    import folium

    m = folium.Map(tiles=None, **kwargs)
    # Instance attributes shadow folium's class lists: no <script src>/<link href> to a CDN.
    m.default_js = []
    m.default_css = []
    m.glyphicons_css = ""  # folium >= 1.0 inlines a glyphicon sheet whose fonts are remote
    if tiles:
        folium.TileLayer("OpenStreetMap", name=TILES_NAME, overlay=True, control=True,
                         show=True).add_to(m)
    return m


def linked_resources(page: str) -> list[str]:
    """The URLs ``page`` would load from outside itself: remote, protocol-relative or
    relative (a file beside it); ``data:`` URIs and ``#`` fragments are inside. Empty for a
    self-contained page. The pages of ``<iframe srcdoc>`` are searched too."""
    out = []
    inner = [html.unescape(m.group(1) if m.group(1) is not None else m.group(2))
             for m in _SRCDOC.finditer(page)]
    page = _SRCDOC.sub('srcdoc=""', page)
    for m in _RESOURCE.finditer(_SCRIPT_BODY.sub(r"\1\2", page)):
        url = next(g for g in m.groups() if g is not None)
        if not url.lower().startswith(_INSIDE):
            out.append(url)
    for doc in inner:
        out += linked_resources(doc)
    return out


def render(m: Any) -> str:
    """The HTML of map ``m`` (from :func:`new_map`) with Leaflet inlined.

    Raises
    ------
    RuntimeError
        If the page still loads something from outside itself (a layer that brought its
        own CDN link): that is a bug here, not bad input.
    """
    import folium

    figure = m.get_root()
    figure.header.add_child(folium.Element(f"<style>{leaflet_css()}</style>"),
                            name="leaflet_css", index=0)
    figure.header.add_child(folium.Element(f"<script>{leaflet_js()}</script>"),
                            name="leaflet_js", index=1)
    page: str = figure.render()
    found = linked_resources(page)
    if found:
        raise RuntimeError(f"map links external resources: {found[:3]}")
    return page
