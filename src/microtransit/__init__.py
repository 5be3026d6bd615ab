"""microtransit: simulate and optimize on-demand shuttle fleets (microtransit).

Implements the Integrated Real-Time Dispatch and Control (IRDC) framework: RTDARS
column-generation dispatch, its autonomous variant RTDARS-SAV, human driver response
delays and MPC rebalancing of idle shuttles to designated idle stops.
"""

import logging

__version__ = "0.1.0"

logging.getLogger("microtransit").addHandler(logging.NullHandler())
