"""Session fixtures: every acceptance scenario of the default car simulated once, in one batch.

One vectorised batch costs about as much as one run, so the suite stays fast.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # the helpers module beside this file

from simulator_lab import Lab, dry_lab_cases, run_lab, straight_brake  # noqa: E402

from roadsurface.simulator import Road  # noqa: E402
from roadsurface.simulator.vehicle import default_vehicle  # noqa: E402


@pytest.fixture(scope="session")
def dry_lab() -> Lab:
    """The default car (ABS on) through the acceptance scenarios."""
    return run_lab(dry_lab_cases())


@pytest.fixture(scope="session")
def no_abs_lab() -> Lab:
    """Straight braking with the ABS switched off."""
    v = default_vehicle().replace(brakes={"abs_enabled": False})
    cases = {f"brake_noabs_{mu}": (straight_brake(25.0, 4.0, mu=mu), Road(mu)) for mu in (0.1, 0.5, 0.9)}
    return run_lab(cases, vehicle=v)
