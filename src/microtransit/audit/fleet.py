"""What the fleet rules (rule 10 of :mod:`microtransit.audit`: :mod:`~microtransit.audit.places`,
:mod:`~microtransit.audit.shifts`, :mod:`~microtransit.audit.breaks`) share: the vehicles
the scenario's ``[[fleet]]`` groups configure, rebuilt from the scenario alone."""

from __future__ import annotations

from microtransit.audit._context import AuditContext
from microtransit.fleet import VehicleSpec, vehicle_specs


def fleet_specs(ctx: AuditContext) -> list[VehicleSpec]:
    """Every vehicle of the audited scenario's fleet, as configured."""
    sc = ctx.scenario
    return vehicle_specs(sc.fleet_groups, fleet=sc.fleet, seats=sc.dispatch.capacity,
                         stop_index=ctx.zone.stop_index, zone_name=ctx.zone.name)
