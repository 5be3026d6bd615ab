"""``microtransit plan``: the smallest fleet per SFL that meets a service target."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from microtransit.config import SFLS, Scenario, apply_options
from microtransit.errors import InputError

#: The flag that sets each argument of the plan: errors name the flag, not the argument.
FLAGS = {"sfl": "--sfl", "seeds": "--seeds", "max_fleet": "--max-fleet", "start": "--start",
         "ridership": "--ridership", "requests_file": "--requests", "dispatcher": "--dispatcher"}


def _hourly(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise InputError(f"must be whole dollars per hour separated by commas, not {text!r}",
                         field="--hourly") from None
    if not values or any(v <= 0 for v in values):
        raise InputError(f"must be positive dollars per hour, not {text!r}", field="--hourly")
    return values


def _fmt(value: float | None, spec: str = "{:.2f}") -> str:
    return "-" if value is None or value != value else spec.format(value)


def register(app: typer.Typer) -> None:
    """Add the ``plan`` command to ``app`` (called by :mod:`microtransit.cli`)."""

    @app.command()
    def plan(
        zone: str = typer.Option(
            "belvedere", help="belvedere | west-atlanta | nyc-midtown | SPEC.toml"),
        ridership: int | None = typer.Option(
            None, min=1, max=3, help="Base day x 1, 2 or 3 (default 1)."),
        requests: Path | None = typer.Option(None, help="A request file (CSV or Parquet)."),
        metric: str = typer.Option(
            "wait_p95", help="wait_p95 | wait_mean | wait_max | travel_p95 | travel_mean"),
        target_min: float = typer.Option(15.0, help="The metric's bound, minutes."),
        over: str = typer.Option(
            "every", help="every (each seed meets the target) | mean (the mean over seeds "
            "does)"),
        seeds: int = typer.Option(3, help="Seeds of SFL I (II-IV are deterministic)."),
        sfl: str = typer.Option(",".join(SFLS), help="SFLs to plan, comma separated."),
        max_fleet: int = typer.Option(30, help="Largest fleet tried."),
        start: int = typer.Option(4, help="Fleet the first SFL's search starts from."),
        hourly: str = typer.Option(
            "35,50", help="Hourly shuttle costs for cost per user, $/h (paper Sec. 4.8)."),
        dispatcher: str | None = typer.Option(
            None, help="cg (RTDARS column generation, default) | insertion"),
        config: Path | None = typer.Option(
            None, help="A scenario TOML for every other field (its fleet, SFL, seed and "
            "demand are replaced)."),
        out: Path = typer.Option(Path("plans/plan"), help="Plan directory to write."),
        force: bool = typer.Option(
            False, help="Replace an earlier plan in OUT (its runs are reused)."),
        executor: str = typer.Option("process", help="serial | process | dask"),
        workers: int | None = typer.Option(
            None, min=1, help="Worker processes (default: CPU count)."),
        scheduler: str | None = typer.Option(
            None, help="Address tcp://HOST:PORT of a running Dask cluster (`dask scheduler`, "
                       "`dask worker`; with --executor dask)."),
        data: Path | None = typer.Option(None, help="Shared data directory."),
    ) -> None:
        """Find, for each SFL, the smallest fleet whose runs meet the target; write
        plan.csv, plan.json and plan.html into OUT."""
        from microtransit.base.paths import data_dir
        from microtransit.experiments import make_executor
        from microtransit.experiments.executors import workers_label
        from microtransit.experiments.fleet_sizing import (
            Evaluation,
            Target,
            check_plan,
            check_plan_dir,
            plan_fleets,
            read_plan_cache,
            write_plan,
        )
        from microtransit.fleet import naming_the_scenario_file, vehicle_specs
        from microtransit.zone import load_zone
        from microtransit.zone.custom import is_spec_path

        try:
            target = Target(metric, target_min, over)  # type: ignore[arg-type]
        except ValueError as exc:
            flag = ("--metric" if "metric" in str(exc) else "--over" if "over" in str(exc)
                    else "--target-min")
            raise InputError(str(exc), field=flag) from None
        hourly_costs = _hourly(hourly)
        base = apply_options(Scenario.from_toml(config) if config else Scenario(),
                             {"dispatcher": dispatcher}, file=config, names=FLAGS)
        # every check plan_fleets makes, here before any work (it makes them again)
        levels, base = check_plan(zone, sfls=[s.strip() for s in sfl.split(",") if s.strip()],
                                  seeds=seeds, ridership=ridership, requests=requests,
                                  base=base, max_fleet=max_fleet, start=start, file=config,
                                  names=FLAGS)
        check_plan_dir(out, force=force)
        data_path = data if is_spec_path(zone) else data_dir(data)
        # check the zone and the request file here, before any worker starts
        z = load_zone(zone, data_dir=data_path)
        with naming_the_scenario_file(config):  # the groups' stop ids, known to the zone
            vehicle_specs(base.fleet_groups, fleet=base.fleet, seats=base.dispatch.capacity,
                          stop_index=z.stop_index, zone_name=z.name)
        if requests is not None:
            from microtransit.demand import read_requests

            read_requests(requests, z, capacity=base.dispatch.capacity,
                          service=base.service_window)
        ex = make_executor(executor, workers=workers, scheduler=scheduler)
        err = Console(stderr=True)
        err.print(f"planning {zone} ({'x' + str(ridership or 1) if requests is None else requests})"
                  f", SFL {','.join(levels)}: {target.label}, {seeds} seeds, fleets up to "
                  f"{max_fleet}, on the {ex.name} executor ({workers_label(ex.workers)})",
                  highlight=False)

        def on_evaluation(e: Evaluation) -> None:
            seeds_txt = (" [" + " ".join(f"{v / 60:.1f}" for v in e.values_s) + "]"
                         if len(e.values_s) > 1 else "")
            err.print(f"  SFL {e.sfl:<3} fleet {e.fleet:>2}: {e.value_s / 60:7.2f} min"
                      f"{seeds_txt} {'meets' if e.meets else 'misses'}", highlight=False)

        result = plan_fleets(
            zone, target=target, sfls=levels, seeds=seeds, ridership=ridership,
            requests=requests, base=base, max_fleet=max_fleet, start=start,
            hourly=hourly_costs, executor=ex, data_dir=data_path,
            cache=read_plan_cache(out), on_evaluation=on_evaluation)
        write_plan(result, out, force=force)

        table = Table(title=f"Fleet plan: {target.label}")
        for col in ("SFL", "fleet", "min at fleet", "fleet-1", "min at fleet-1",
                    *(f"$/user @{h}" for h in hourly_costs), "runs"):
            table.add_column(col, justify="left" if col == "SFL" else "right")
        for p in result.sfls:
            found, below = p.found, p.below
            table.add_row(
                p.sfl, str(p.fleet) if p.fleet is not None else f"> {max_fleet}",
                _fmt(None if found is None else found.value_s / 60),
                "-" if p.fleet is None or p.fleet == 1 else str(p.fleet - 1),
                _fmt(None if below is None else below.value_s / 60),
                *(_fmt(p.cost_per_user(h)) for h in hourly_costs), str(p.runs))
        Console().print(table)
        Console().print(f"{result.simulated} runs simulated, {result.reused} reused, "
                        f"{result.wall_s:.1f} s; plan written to [bold]{out}[/]")
