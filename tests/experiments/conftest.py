"""Make the stand-in run function importable by spawned worker processes.

pytest imports this directory as the package ``experiments`` without putting ``tests/``
on ``sys.path``; process-pool and Dask workers unpickle ``experiments.standin.fake_run``
by name, and they inherit the parent's ``sys.path`` (spawn start method).
"""

from __future__ import annotations

import sys
from pathlib import Path

_TESTS = str(Path(__file__).resolve().parents[1])
if _TESTS not in sys.path:
    sys.path.append(_TESTS)
