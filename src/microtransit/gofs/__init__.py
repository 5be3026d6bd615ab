"""GOFS (General On-Demand Feed Specification, MobilityData) for a microtransit service.

:func:`build_feed` makes the static files of a zone's feed and :func:`write_feed` writes
them (``microtransit gofs``); :func:`quote_wait` answers the dynamic ``wait_time`` query
from a running day's vehicles, as the cheapest-insertion dispatcher would plan the ride
now. The schemas the files are checked against ship in ``gofs/schemas``.
"""

from microtransit.gofs.feed import (
    FEED_FILES,
    GOFS_VERSION,
    FeedSettings,
    build_feed,
    feed_settings,
    schema,
    wait_time_document,
    write_feed,
)

__all__ = [
    "FEED_FILES",
    "GOFS_VERSION",
    "FeedSettings",
    "build_feed",
    "feed_settings",
    "schema",
    "wait_time_document",
    "write_feed",
]
