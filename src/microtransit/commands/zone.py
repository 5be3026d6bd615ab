"""``microtransit zone build|show|stops``: build a zone (cached), print what it holds, list
its stops."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from microtransit.zone.params import ZoneParams

ZONE_HELP = "belvedere | west-atlanta | nyc-midtown | a zone spec file SPEC.toml"


def _params(path: Path | None) -> ZoneParams:
    return ZoneParams.from_toml(path) if path is not None else ZoneParams()


def _print_counts(zone_name: str, counts: dict[str, object]) -> None:
    table = Table(title=f"zone {zone_name}", show_header=False)

    def row(label: str, key: str, fmt: str = "{}") -> None:
        if key in counts:
            table.add_row(label, fmt.format(counts[key]))

    row("stops (total)", "stops")
    row("existing stops (bus stops + stations)", "existing_stops")
    row("  of which rail stations", "stations")
    row("new virtual stops", "new_stops")
    row("idle stops", "idle_stops")
    names = counts.get("idle_stop_names")
    if isinstance(names, list):
        table.add_row("  idle stop names", "; ".join(str(n) for n in names))
    row("stops with an access link", "access_links")
    row("network nodes", "network_nodes")
    row("network edges (directed)", "network_edges")
    row("network km (directed edges)", "network_km", "{:.1f}")
    row("street km (each street once)", "street_km", "{:.1f}")
    mean = counts.get("mean_stop_time_s")
    if isinstance(mean, float):
        table.add_row("mean stop-to-stop time", f"{mean:.0f} s ({mean / 60:.1f} min)")
    mx = counts.get("max_stop_time_s")
    if isinstance(mx, float):
        table.add_row("max stop-to-stop time", f"{mx:.0f} s ({mx / 60:.1f} min)")
    Console().print(table)


def _print_extract_report(meta: dict[str, Any], tolerance_m: float) -> None:
    """What reading an OSM extract cut and dropped, the speeds, and the far stops."""
    r = meta.get("network_report")
    if not isinstance(r, dict):
        return
    console = Console()
    dropped = ", ".join(f"{k} {v}" for k, v in sorted(r["dropped"].items(),
                                                      key=lambda kv: -kv[1]))
    console.print(
        f"OSM extract {r['file']}: {r['ways_kept']} of {r['highway_ways']} highway ways kept "
        f"({r['bus_service_ways']} service roads, {r['busways']} busways); "
        f"{r['ways_cut_at_edge']} cut at the extract's edge ({r['missing_node_refs']} missing "
        f"nodes), {r['ways_beyond_edge']} wholly beyond it; not roads for a shuttle: "
        f"{dropped or 'none'}", highlight=False, markup=False)
    console.print(
        f"dropped from {r['edges_read']} directed edges: {r['edges_beyond_service_area']} "
        f"beyond the service area + crop buffer ({r['km_beyond_service_area']:.1f} km), "
        f"{r['edges_not_strongly_connected']} not strongly connected to the rest "
        f"({r['km_not_strongly_connected']:.1f} km)", highlight=False, markup=False)
    unparsed = r.get("maxspeed_unparsed") or {}
    console.print(
        f"speeds: {r['maxspeed_edges']} edges from maxspeed, {r['default_speed_edges']} at "
        "their class's [params] speed"
        + (f"; maxspeed values not understood: {', '.join(unparsed)}" if unparsed else ""),
        highlight=False, markup=False)
    speed_km = meta.get("speed_km") or {}
    console.print("km of road by km/h: " + ", ".join(
        f"{k}: {v:.1f}" for k, v in sorted(speed_km.items(), key=lambda kv: float(kv[0]))),
        highlight=False, markup=False)
    far = meta.get("far_stops") or []
    if far:
        table = Table(title=f"{len(far)} stops farther than the snap tolerance "
                            f"({tolerance_m:g} m) from every road: joined by access links")
        for col in ("stop_id", "stop_name", "to road (m)", "access link (m)"):
            table.add_column(col)
        for f in far:
            table.add_row(escape(str(f["stop_id"])), escape(str(f["stop_name"])),
                          f"{f['snap_m']:.0f}",
                          f"{f['access_m']:.0f}")
        console.print(table)


def register(app: typer.Typer) -> None:
    """Add the ``zone build`` and ``zone show`` commands to ``app`` as the ``zone``
    group (called by :mod:`microtransit.cli`)."""
    zone_app = typer.Typer(help="Build and inspect service zones.", no_args_is_help=True)

    @zone_app.command("build")
    def build(
        zone: str = typer.Argument(..., help=ZONE_HELP),
        data: Path | None = typer.Option(None, help="Shared data directory."),
        rebuild: bool = typer.Option(False, help="Rebuild even if a cached zone exists."),
        params: Path | None = typer.Option(None, help="ZoneParams TOML file."),
    ) -> None:
        """Build a zone (or load it from the cache) and say where it is cached."""
        from microtransit.zone import cache_path, load_zone
        from microtransit.zone.build import zone_counts

        p = _params(params)
        z = load_zone(zone, data_dir=data, params=p, rebuild=rebuild)
        _print_counts(z.name, zone_counts(z))
        _print_extract_report(z.meta, float(z.meta.get("params", {}).get("snap_tolerance_m", 25.0)))
        Console().print(f"cached at {cache_path(zone, data_dir=data, params=p)}")

    @zone_app.command("show")
    def show(
        zone: str = typer.Argument(..., help=ZONE_HELP),
        data: Path | None = typer.Option(None, help="Shared data directory."),
        map_file: Path | None = typer.Option(None, "--map", help="Write a folium HTML map."),
        params: Path | None = typer.Option(None, help="ZoneParams TOML file."),
        force: bool = typer.Option(False, help="Replace an existing file at --map."),
    ) -> None:
        """Print a zone's counts and travel times; optionally write its map."""
        from microtransit.base.outputs import check_output_file
        from microtransit.zone import load_zone

        if map_file is not None:
            check_output_file(map_file, force=force, flag="--map")
        from microtransit.zone.build import zone_counts
        from microtransit.zone.maps import write_zone_map

        z = load_zone(zone, data_dir=data, params=_params(params))
        _print_counts(z.name, zone_counts(z))
        _print_extract_report(z.meta, float(z.meta.get("params", {}).get("snap_tolerance_m", 25.0)))
        if map_file is not None:
            write_zone_map(z, map_file)
            Console().print(f"wrote {map_file}")

    @zone_app.command("stops")
    def stops(
        zone: str = typer.Argument(..., help=ZONE_HELP),
        data: Path | None = typer.Option(None, help="Shared data directory."),
        params: Path | None = typer.Option(None, help="ZoneParams TOML file."),
        csv: Path | None = typer.Option(None, "--csv",
                                        help="Also write the list as a CSV file."),
        force: bool = typer.Option(False, help="Replace an existing file at --csv."),
    ) -> None:
        """List a zone's stops: id, name, kind, lat, lon, idle (new-NNN are virtual stops)."""
        from microtransit.base._atomic import atomic_write_text
        from microtransit.base.outputs import check_output_file
        from microtransit.zone import load_zone

        if csv is not None:
            check_output_file(csv, force=force, flag="--csv")
        z = load_zone(zone, data_dir=data, params=_params(params))
        rows = stop_rows(z)
        table = Table(title=f"zone {z.name}: {z.n_stops} stops")
        for col in STOP_COLUMNS:
            table.add_column(col, justify="right" if col in ("lat", "lon") else "left")
        for row in rows:
            table.add_row(*(escape(v) for v in row))
        Console().print(table)
        if csv is not None:
            import io

            import pandas as pd

            buf = io.StringIO()
            pd.DataFrame(rows, columns=list(STOP_COLUMNS)).to_csv(buf, index=False)
            atomic_write_text(csv, buf.getvalue())
            Console().print(f"wrote {csv}", highlight=False, markup=False)

    app.add_typer(zone_app, name="zone")


STOP_COLUMNS = ("stop_id", "stop_name", "kind", "lat", "lon", "idle")


def stop_rows(zone: Any) -> list[tuple[str, ...]]:
    """One row of :data:`STOP_COLUMNS` per stop, in the zone's stop order (coordinates to
    1e-6 degree, about 0.1 m; ``idle`` is ``yes`` for an idle stop)."""
    idle = {int(i) for i in zone.idle_stops}
    return [(str(zone.stop_id[k]), str(zone.stop_name[k]), str(zone.stop_kind[k]),
             f"{float(zone.stop_lat[k]):.6f}", f"{float(zone.stop_lon[k]):.6f}",
             "yes" if k in idle else "")
            for k in range(zone.n_stops)]
