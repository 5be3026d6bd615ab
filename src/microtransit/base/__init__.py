"""The package's base helpers, which every layer may use and which use none of them.

- :mod:`~microtransit.base.paths`: where the shared raw data, the shipped inputs and the
  cache are found.
- :mod:`~microtransit.base.outputs`: output directories the tool owns (markers, checks
  before work, the atomic swap; docs/simulation.md "Where the tool writes").
- :mod:`~microtransit.base._atomic`: writing one file all at once.
- :mod:`~microtransit.base.offline`: self-contained HTML maps (Leaflet inlined, no CDN).
- :mod:`~microtransit.base.registry`: the dispatchers and rebalancers a scenario names.

Nothing is imported here, so reaching one helper loads no other.
"""
