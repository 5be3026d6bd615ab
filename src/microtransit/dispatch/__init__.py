"""Dispatch: route evaluation, RTDARS column generation (HiGHS), insertion baseline."""
