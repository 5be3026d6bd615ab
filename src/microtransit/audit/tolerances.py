"""The audit's tolerances: how far a recorded value may lie from the recomputed one."""

TOL = 1e-6  # seconds
TOL_M = 1e-3  # metres
TOL_DEG = 1e-9  # degrees of latitude or longitude (about 0.1 mm)
# ride limits: float round-off, and the dispatchers' 1e-6 s slack on each re-plan of a ride
RIDE_TOL_S = 1e-3
