"""The API v1 (docs/service.md "API v1"): riders, vehicles, operator and the clock.

Every route is a thin call into :class:`~microtransit.service.core.Service`, which checks,
applies, journals and answers under its lock. Sync routes: FastAPI runs them in its
thread pool, and the service's lock keeps the day sequential.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Header, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from microtransit.service.core import Service

router = APIRouter(prefix="/v1")


def service(request: Request) -> Service:
    """The app's :class:`Service` (a FastAPI dependency for any router's routes)."""
    svc: Service = request.app.state.service
    # 503 while the state is rebuilt after a failed write, or (but reads) while stopping
    svc.check_usable(read=request.method in ("GET", "HEAD"))
    return svc


class Place(BaseModel):
    """A stop id, or a point snapped to the nearest stop inside the zone."""

    model_config = ConfigDict(extra="forbid")
    stop: str | None = None
    lat: float | None = None
    lon: float | None = None


class RideRequest(BaseModel):
    """``POST /v1/requests``: a ride for ``passengers`` persons, now (the default) or at
    ``t_request``, or booked now for a pickup at ``pickup_at`` (a prebooked ride); times in
    seconds since midnight, within the booking horizon."""

    model_config = ConfigDict(extra="forbid")
    pickup: Place
    dropoff: Place
    passengers: int = Field(1, strict=True)
    t_request: float | None = None
    pickup_at: float | None = None
    request_id: str | None = None
    user_id: str | None = None


class Advance(BaseModel):
    """``POST /v1/clock/advance``: move the virtual clock to ``to`` seconds since midnight."""

    model_config = ConfigDict(extra="forbid")
    to: float


def _given(model: BaseModel) -> dict[str, Any]:
    return model.model_dump(exclude_none=True)


@router.get("/health")
def health(svc: Service = Depends(service)) -> dict[str, Any]:
    """200 once the service is ready (its state rebuilt from the store)."""
    return svc.health()


@router.post("/requests", status_code=201)
def post_request(body: RideRequest, svc: Service = Depends(service),
                 idempotency_key: str | None = Header(None)) -> JSONResponse:
    """Book a ride: 201 with its id, status and quoted pickup time."""
    status, reply = svc.submit(_given(body), idempotency_key)
    return JSONResponse(reply, status_code=status)


@router.get("/requests/{request_id}")
def get_request(request_id: int, svc: Service = Depends(service)) -> dict[str, Any]:
    """A ride's status (pending, assigned, onboard, completed, cancelled), vehicle, ETAs."""
    return svc.request(request_id)


@router.delete("/requests/{request_id}")
def delete_request(request_id: int, svc: Service = Depends(service),
                   at: float | None = None) -> JSONResponse:
    """Cancel a ride before its pickup: at the clock, or at ``at`` (seconds since
    midnight, not before the clock). 200 with its status; 409 once it is picked up."""
    status, reply = svc.cancel(request_id, at)
    return JSONResponse(reply, status_code=status)


@router.get("/vehicles/{vehicle_id}/plan")
def get_plan(vehicle_id: int, svc: Service = Depends(service)) -> dict[str, Any]:
    """The vehicle's next stops, with who boards and who alights at each."""
    return svc.plan(vehicle_id)


class VehicleEvent(BaseModel):
    """``POST /v1/vehicles/{id}/events``: what a vehicle did at ``t`` (seconds since
    midnight): ``arrived`` / ``departed`` (``stop``), ``picked_up`` / ``dropped_off`` /
    ``no_show`` (``request``, the id the service gave), ``position`` (``lat``, ``lon``),
    or ``acknowledged`` (``version``: the plan's, with ``--acknowledge required``)."""

    model_config = ConfigDict(extra="forbid")
    type: str
    t: float
    stop: str | None = None
    request: int | None = Field(None, strict=True)
    version: int | None = Field(None, strict=True)
    lat: float | None = None
    lon: float | None = None


@router.get("/vehicles")
def get_plans(svc: Service = Depends(service)) -> list[dict[str, Any]]:
    """Every vehicle's plan, as ``/v1/vehicles/{id}/plan`` gives it."""
    return svc.plans()


@router.post("/vehicles/{vehicle_id}/events", status_code=201)
def post_event(vehicle_id: int, body: VehicleEvent, svc: Service = Depends(service),
               idempotency_key: str | None = Header(None)) -> JSONResponse:
    """Report a vehicle event: 201 once it is checked against the plan and stored."""
    status, reply = svc.event(vehicle_id, _given(body), idempotency_key)
    return JSONResponse(reply, status_code=status)


@router.get("/log")
def get_log(svc: Service = Depends(service)) -> dict[str, Any]:
    """The day's trips, legs and epochs so far (what ``microtransit replay`` writes)."""
    return svc.tables()


@router.post("/clock/advance")
def post_advance(body: Advance, svc: Service = Depends(service)) -> JSONResponse:
    """Move the virtual clock forward, deciding every epoch that starts before ``to``."""
    status, reply = svc.advance(body.to)
    return JSONResponse(reply, status_code=status)


@router.get("/state")
def get_state(svc: Service = Depends(service)) -> dict[str, Any]:
    """Vehicles, plans, open requests and the day's KPIs so far."""
    return svc.state()
