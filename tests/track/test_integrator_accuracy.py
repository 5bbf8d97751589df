"""The integration of the tracking runs (Rosenbrock-W, 1 ms control period: two fixed 0.5 ms
sub-steps, and the default adaptive sub-stepping with one sub-step) against an independent one:
CVODES (BDF, tolerances 1e-11) on the same controlled run, same control sampling, perturbed
plant.

The runs use the tracker without its toe guards (``SMOOTH``): the landing's clearance guard is
a stiff one-sided law (barrier rate 150 1/s) whose active set switches, and with it the pose
after the landing stance differs between integrators by up to 2e-3 rad (the touchdown still
agrees to 1e-6 s and 5e-7 m); the integration is checked on the smooth law."""

import numpy as np
import pytest

from catjump_opt.track.controller import TrackerOptions
from catjump_opt.track.plant import PlantSpec
from catjump_opt.track.runner import RunSettings
from catjump_opt.track.session import TrackSession

pytestmark = pytest.mark.slow  # one CVODES run: ~20-40 s

PLANT = PlantSpec(mass_error=0.1, disturbance=0.3, seed=2)
SMOOTH = TrackerOptions(release_accel=None, clearance_margin=None)


@pytest.fixture(scope="module")
def cvodes_run(synthetic_run):
    s = TrackSession.load(synthetic_run, settings=RunSettings(integrator="cvodes",
                                                              warm_run=False, tracker=SMOOTH))
    return s.run("tvlqr", PLANT)


def _roof(run):
    e = [e for e in run.result.events if e.mode_after == "F:roof"][0]
    return e.t, e.x_minus[:2]


def test_two_fixed_sub_steps_agree_with_cvodes_under_tvlqr(synthetic_run, cvodes_run):
    s = TrackSession.load(synthetic_run, settings=RunSettings(integrator="rosw", substeps=2,
                                                              warm_run=False, tracker=SMOOTH))
    ref, new = cvodes_run, s.run("tvlqr", PLANT)
    assert ref.metrics.landed and new.metrics.landed
    assert [e.name for e in new.result.events] == [e.name for e in ref.result.events]
    (t_ref, p_ref), (t_new, p_new) = _roof(ref), _roof(new)
    assert abs(t_new - t_ref) < 1e-6  # measured 0.3 us
    assert np.linalg.norm(p_new - p_ref) < 5e-7  # measured 0.1 um
    assert np.abs(new.result.x[-1, :12] - ref.result.x[-1, :12]).max() < 2e-5  # 3e-6 rad


def test_default_adaptive_sub_steps_agree_with_cvodes_under_tvlqr(synthetic_run, cvodes_run):
    """The default (``RunSettings()``): one ROS34PW2 sub-step per 1 ms period, sub-divided
    where the embedded estimate of the position error exceeds 1e-4 (``DEFAULT_TOL``): the
    touchdown as close to CVODES as with two fixed sub-steps (from the whole jump's lift-off
    ~50x closer: docs/tracking.md); the pose after the landing stance, where every step is a
    single sub-step with its larger per-step error, 2.8e-5 rad off (two sub-steps: 3e-6 rad).
    Measured: touchdown 0.08 us and 0.1 um from CVODES (two sub-steps: 0.3 us, 0.1 um)."""
    settings = RunSettings(warm_run=False, tracker=SMOOTH)
    opts = settings.integrator_options()
    assert (settings.integrator, opts.n_substeps, opts.tol) == ("rosw", 1, 1e-4)
    s = TrackSession.load(synthetic_run, settings=settings)
    new = s.run("tvlqr", PLANT)
    ref = cvodes_run
    assert ref.metrics.landed and new.metrics.landed
    assert [e.name for e in new.result.events] == [e.name for e in ref.result.events]
    (t_ref, p_ref), (t_new, p_new) = _roof(ref), _roof(new)
    assert abs(t_new - t_ref) < 1e-6
    assert np.linalg.norm(p_new - p_ref) < 5e-7
    assert np.abs(new.result.x[-1, :12] - ref.result.x[-1, :12]).max() < 5e-5  # 2.8e-5 rad
