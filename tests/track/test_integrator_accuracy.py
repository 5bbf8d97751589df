"""The default integration of the tracking runs (Rosenbrock-W, 1 ms control period, two 0.5 ms
sub-steps) against an independent one: CVODES (BDF, tolerances 1e-11) on the same controlled
run, same control sampling, perturbed plant."""

import numpy as np
import pytest

from catjump_opt.track.plant import PlantSpec
from catjump_opt.track.runner import RunSettings
from catjump_opt.track.session import TrackSession

pytestmark = pytest.mark.slow  # one CVODES run: ~20-40 s


def _roof(run):
    e = [e for e in run.result.events if e.mode_after == "F:roof"][0]
    return e.t, e.x_minus[:2]


def test_default_integration_agrees_with_cvodes_under_tvlqr(synthetic_run):
    plant = PlantSpec(mass_error=0.1, disturbance=0.3, seed=2)
    runs = {}
    for integ in ("cvodes", "rosw"):
        s = TrackSession.load(synthetic_run, settings=RunSettings(integrator=integ,
                                                                  warm_run=False))
        runs[integ] = s.run("tvlqr", plant)
    ref, new = runs["cvodes"], runs["rosw"]
    assert ref.metrics.landed and new.metrics.landed
    assert [e.name for e in new.result.events] == [e.name for e in ref.result.events]
    (t_ref, p_ref), (t_new, p_new) = _roof(ref), _roof(new)
    assert abs(t_new - t_ref) < 1e-6  # measured 0.3 us
    assert np.linalg.norm(p_new - p_ref) < 5e-7  # measured 0.1 um
    assert np.abs(new.result.x[-1, :12] - ref.result.x[-1, :12]).max() < 2e-5  # 3e-6 rad
