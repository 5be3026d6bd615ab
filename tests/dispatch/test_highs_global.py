"""The dispatcher keeps working after other code in the process used HiGHS its own way."""

from __future__ import annotations

import highspy
import numpy as np

from microtransit.config import DispatchParams
from microtransit.dispatch import ColumnGenerationDispatcher, RequestTable, VehicleState
from microtransit.zone import grid_zone

from .helpers import dispatch_once


def test_cg_after_a_default_highs_object():
    # A plain highspy.Highs() run starts HiGHS's process-wide thread pool with its default
    # size; a dispatcher insisting on another thread count would then fail every solve.
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.addVar(0.0, 1.0)
    h.changeColCost(0, 1.0)
    h.run()
    z = grid_zone(3, 3)
    req = RequestTable(pickup=np.array([4]), dropoff=np.array([8]), passengers=np.array([1]),
                       t_request=np.array([0.0]), direct_s=np.array([80.0]),
                       max_ride_s=np.array([680.0]))
    res = dispatch_once(
        ColumnGenerationDispatcher(DispatchParams()), t_epoch=30.0,
        vehicles=[VehicleState(0, 0, 60.0)], pending=[0], requests=req,
                        times=z.time_s)
    assert res.stats.status == "optimal"
    assert res.assigned == {0: 0}
