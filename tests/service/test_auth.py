"""Roles and tokens: every endpoint against every kind of caller, allowed and refused, each
refusal logged; the rate limit; ``serve token add``."""

from __future__ import annotations

import logging
import sqlite3
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from microtransit.cli import app as cli_app
from microtransit.service.auth import Principal, RateLimiter, Tokens, decide, token_hash

from .conftest import T0

Client = Any


def _tokens(client: Client) -> Tokens:
    tokens: Tokens = client.app.state.tokens
    return tokens


def _callers(client: Client) -> dict[str, str | None]:
    """A token of every kind, and the bad ones."""
    t = _tokens(client)
    out: dict[str, str | None] = {}
    out["operator"] = t.add("operator")[1]
    out["rider_a"] = t.add("rider")[1]
    out["rider_b"] = t.add("rider")[1]
    out["vehicle_0"] = t.add("vehicle", vehicle=0)[1]
    out["vehicle_1"] = t.add("vehicle", vehicle=1)[1]
    out["expired"] = t.add("operator", expires_at=time.time() - 1)[1]
    good = out["operator"]
    assert good is not None
    out["tampered"] = good[:-1] + ("A" if good[-1] != "A" else "B")
    out["malformed"] = "not-a-token"
    out["missing"] = None
    return out


def _call(client: Client, token: str | None, method: str, path: str,
          body: dict[str, Any] | None = None) -> int:
    headers = {} if token is None else {"Authorization": f"Bearer {token}"}
    r = client.request(method, path, json=body, headers=headers)
    return int(r.status_code)


BOOK = {"pickup": {"stop": "s1"}, "dropoff": {"stop": "s14"}, "passengers": 1}
BAD = ("expired", "tampered", "malformed", "missing")


def test_every_endpoint_against_every_caller(open_service, caplog) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    who = _callers(client)
    # rider A's request (0) and rider B's (1), booked through the API as themselves
    assert _call(client, who["rider_a"], "POST", "/v1/requests", BOOK) == 201
    assert _call(client, who["rider_b"], "POST", "/v1/requests", BOOK) == 201
    svc = client.app.state.service
    assert svc.riders[0].user_id != svc.riders[1].user_id
    ok = {"operator"}
    cases: list[tuple[str, str, dict[str, Any] | None, dict[str, int]]] = [
        ("GET", "/v1/health", None, dict.fromkeys(who, 200)),
        ("GET", "/gofs/1/en/gofs.json", None, dict.fromkeys(who, 200)),
        ("GET", "/gofs/1/en/wait_time?pickup_lat=33.7&pickup_lon=-84.3", None,
         dict.fromkeys(who, 200)),
        ("POST", "/v1/requests", BOOK, {"operator": 201, "rider_a": 201, "rider_b": 201,
                                        "vehicle_0": 403, "vehicle_1": 403}),
        ("GET", "/v1/requests/0", None, {"operator": 200, "rider_a": 200, "rider_b": 404,
                                         "vehicle_0": 403, "vehicle_1": 403}),
        ("GET", "/v1/requests/1", None, {"operator": 200, "rider_a": 404, "rider_b": 200,
                                         "vehicle_0": 403, "vehicle_1": 403}),
        ("GET", "/v1/requests/999", None, {"operator": 404, "rider_a": 404, "rider_b": 404,
                                           "vehicle_0": 403, "vehicle_1": 403}),
        # cancelling: the rider its own (a second time: the same answer), operators any
        ("DELETE", "/v1/requests/0", None, {"operator": 200, "rider_a": 200, "rider_b": 404,
                                            "vehicle_0": 403, "vehicle_1": 403}),
        ("DELETE", "/v1/requests/1", None, {"operator": 200, "rider_a": 404, "rider_b": 200,
                                            "vehicle_0": 403, "vehicle_1": 403}),
        ("DELETE", "/v1/requests/999", None, {"operator": 404, "rider_a": 404,
                                              "rider_b": 404, "vehicle_0": 403,
                                              "vehicle_1": 403}),
        ("GET", "/v1/vehicles/0/plan", None, {"operator": 200, "rider_a": 403, "rider_b": 403,
                                              "vehicle_0": 200, "vehicle_1": 403}),
        ("POST", "/v1/vehicles/1/events", {"type": "position", "t": T0, "lat": 33.7,
                                           "lon": -84.3},
         {"operator": 201, "rider_a": 403, "rider_b": 403, "vehicle_0": 403, "vehicle_1": 201}),
        ("GET", "/v1/vehicles", None, {}),
        ("GET", "/v1/state", None, {}),
        ("GET", "/v1/log", None, {}),
        ("POST", "/v1/clock/advance", {"to": T0 + 30}, {}),
        ("GET", "/console/state.json", None, {}),
        ("GET", "/console/zone.json", None, {}),
        ("GET", "/openapi.json", None, {}),
    ]
    counts: Counter[str] = Counter()
    caplog.set_level(logging.WARNING, logger="microtransit.service.auth")
    refusals = 0
    for method, path, body, expected in cases:
        for name, token in who.items():
            want = expected.get(name)
            if want is None:  # operators only: 200; a bad token 401; every other role 403
                want = 401 if name in BAD else (200 if name in ok else 403)
            elif name in BAD and not (path.startswith("/gofs/") or path == "/v1/health"):
                want = 401
            got = _call(client, token, method, path, body)
            assert got == want, (method, path, name, got)
            counts[f"{got}"] += 1
            # the guard's refusals: all but the operator's 404 (the app's: no such request)
            refusals += got in (401, 403, 404) and not (name == "operator" and got == 404)
    logged = [r for r in caplog.records if r.name == "microtransit.service.auth"]
    assert len(logged) == refusals  # every refusal of the guard, logged
    assert all("refused" in r.getMessage() for r in logged)
    print("auth matrix:", dict(sorted(counts.items())))


def test_a_rider_books_only_as_itself(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    tid, token = _tokens(client).add("rider")
    h = {"Authorization": f"Bearer {token}"}
    r = client.post("/v1/requests", json={**BOOK, "user_id": "someone-else"}, headers=h)
    assert r.status_code == 403
    assert r.json()["error"]["field"] == "user_id"
    assert client.post("/v1/requests", json=BOOK, headers=h).status_code == 201
    assert client.app.state.service.riders[0].user_id == Principal(tid, "rider").subject


def test_no_token_in_the_store_means_nothing_is_checked(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    assert client.get("/v1/state").status_code == 200
    _tokens(client).add("rider")
    assert client.get("/v1/state").status_code == 401


def test_cookie_opens_the_console_for_reading_only(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()
    _, op = _tokens(client).add("operator")
    r = client.get("/console")
    assert r.status_code == 401
    assert "<form" in r.text  # the login page
    r = client.post("/console/login", data={"token": op}, follow_redirects=False)
    assert r.status_code == 303
    assert "httponly" in r.headers["set-cookie"].lower()
    assert client.get("/console").status_code == 200
    assert client.get("/console/state.json").status_code == 200
    # the cookie never authorizes a change
    assert client.post("/v1/clock/advance", json={"to": T0 + 30}).status_code == 401


def test_rate_limit_answers_429_with_retry_after(open_service) -> None:  # type: ignore[no-untyped-def]
    clock = [0.0]
    client = open_service()
    client.app.state.limiter = RateLimiter(rate=1.0, burst=3, clock=lambda: clock[0])
    t = _tokens(client)
    car = {"Authorization": f"Bearer {t.add('vehicle', vehicle=0)[1]}"}
    op = {"Authorization": f"Bearer {t.add('operator')[1]}"}
    plan = "/v1/vehicles/0/plan"
    assert [client.get(plan, headers=car).status_code for _ in range(4)] == [
        200, 200, 200, 429]
    r = client.get(plan, headers=car)
    assert r.status_code == 429
    assert r.headers["retry-after"] == "1"
    clock[0] += 1.0  # one more a second
    assert client.get(plan, headers=car).status_code == 200
    assert client.get(plan, headers=car).status_code == 429
    # anyone without a token is limited by address, on the open paths too
    assert [client.get("/v1/health").status_code for _ in range(4)] == [200, 200, 200, 429]
    # operators are not limited
    assert {client.get("/v1/state", headers=op).status_code for _ in range(10)} == {200}


def test_policy_by_hand() -> None:
    rider = Principal(7, "rider")
    owner = {0: rider.subject, 1: "rider-8"}.get
    assert decide("GET", "/v1/requests/0", rider, owner) is None
    assert decide("DELETE", "/v1/requests/1", rider, owner) == (404, "not this rider's request")
    assert decide("GET", "/v1/requests/x", rider, owner) == (404, "no such request")
    car = Principal(3, "vehicle", vehicle=2)
    assert decide("GET", "/v1/vehicles/2/plan", car, owner) is None
    assert decide("GET", "/v1/vehicles/02/plan", car, owner) is not None
    assert decide("POST", "/v1/requests", car, owner) is not None


def test_token_add_prints_the_token_alone_and_stores_its_hash(tmp_path: Path) -> None:
    db = tmp_path / "svc.sqlite"
    res = CliRunner().invoke(cli_app, ["serve", "token", "add", "--role", "operator",
                                       "--db", f"sqlite:///{db}"])
    assert res.exit_code == 0, res.output
    token = res.stdout.strip().splitlines()[-1]
    assert token.startswith("mt_")
    assert len(token) >= 40
    with sqlite3.connect(db) as conn:
        rows = conn.execute("select token_hash, role, vehicle from tokens").fetchall()
        dump = "\n".join(conn.iterdump())
    assert rows == [(token_hash(token), "operator", None)]
    assert token not in dump
    for args, field in ((["--role", "vehicle"], "--vehicle"),
                        (["--role", "rider", "--vehicle", "1"], "--vehicle"),
                        (["--role", "king"], "--role")):
        res = CliRunner().invoke(cli_app, ["serve", "token", "add", *args, "--db",
                                           f"sqlite:///{db}"])
        assert res.exit_code != 0
        assert getattr(res.exception, "field", None) == field


def test_a_vehicle_token_is_for_a_vehicle_of_the_fleet(open_service) -> None:  # type: ignore[no-untyped-def]
    client = open_service()  # three shuttles
    with pytest.raises(Exception, match="not in the fleet"):
        _tokens(client).add("vehicle", vehicle=3, fleet=3)


def test_replay_runs_with_an_operator_token(open_service, grid, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from microtransit.service.replay import replay

    from .conftest import day_rows
    from .test_replay import write_day

    day = tmp_path / "day.csv"
    write_day(day, day_rows(5, 8))
    client = open_service()
    _, op = _tokens(client).add("operator")
    with pytest.raises(Exception, match="401"):  # the guard is on: no token, no replay
        replay(day, client, out_dir=tmp_path / "refused", zone=grid)
    client.headers["Authorization"] = f"Bearer {op}"
    out = replay(day, client, out_dir=tmp_path / "run", zone=grid)
    assert out.result.summary["audit"] == "passed"
    assert len(out.result.trips) == 8


def test_tokens_in_the_store_at_start_are_checked_without_a_query(open_service, tmp_path) -> None:  # type: ignore[no-untyped-def]
    # the guard runs on the event loop: a token's first call must not wait for the store
    import sqlalchemy as sa

    from microtransit.service import Store, sqlite_url

    store = Store(sqlite_url(tmp_path / "svc"))
    early = Tokens(store)
    operator = early.add("operator")[1]
    car = early.add("vehicle", vehicle=0)[1]
    expired = early.add("operator", expires_at=time.time() - 1)[1]
    store.close()
    client = open_service()
    engine = client.app.state.service.store.engine
    queries: list[str] = []
    sa.event.listen(engine, "before_cursor_execute",
                    lambda _c, _cur, sql, *_a: queries.append(sql))
    assert _call(client, operator, "GET", "/v1/state") == 200
    assert _call(client, car, "GET", "/v1/vehicles/0/plan") == 200
    assert _call(client, expired, "GET", "/v1/state") == 401
    assert not [q for q in queries if "tokens" in q]
    # one issued after the start is looked up when first seen
    later = Tokens(client.app.state.service.store).add("rider")[1]
    queries.clear()
    assert _call(client, later, "GET", "/v1/requests/0") == 404
    assert [q for q in queries if "tokens" in q]
