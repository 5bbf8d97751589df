"""A lift-off long before a stance's planned one is a hop, not a switch (``early_liftoff``).

``next_phase`` decides the switch from the contact mode the simulator reports; both trackers
(Python and compiled) take their switches from it.  Checked on phase tables written out by
hand: which reported mode at which phase time switches to which phase.
"""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from catjump_opt.errors import ConfigError
from catjump_opt.track.compiled import CompiledTracker
from catjump_opt.track.controller import PhaseTracker, TrackerOptions, next_phase


def _ph(name, label, duration):
    return SimpleNamespace(name=name, label=label, duration=duration, is_flight=label == "flight")


PHASES = (_ph("push", "R:floor", 0.2), _ph("flight1", "flight", 0.2),
          _ph("kick", "R:wall", 0.03), _ph("flight2", "flight", 0.05),
          _ph("land", "F:roof", 0.05))


@pytest.mark.parametrize("s, want", [(0.0, None), (0.1, None), (0.169, None), (0.171, 1),
                                     (0.19, 1), (0.25, 1)])
def test_a_liftoff_more_than_30_ms_before_the_reference_one_is_not_a_switch(s, want):
    assert next_phase(TrackerOptions(), PHASES, 0, "flight", s) == want


def test_a_short_kick_switches_at_any_liftoff():
    assert next_phase(TrackerOptions(), PHASES, 2, "flight", 0.0) == 3  # 30 ms: the window


def test_touchdowns_and_skipped_flights_switch_at_any_time():
    opts = TrackerOptions()
    assert next_phase(opts, PHASES, 1, "R:wall", 0.001) == 2  # an early touchdown is real
    assert next_phase(opts, PHASES, 0, "R:wall", 0.01) == 2  # flight1 skipped
    assert next_phase(opts, PHASES, 0, "F:roof", 0.15) is None  # two phases ahead: no
    assert next_phase(opts, PHASES, 3, "F:roof", 0.0) == 4


def test_the_fraction_is_an_option():
    assert next_phase(TrackerOptions(early_liftoff=None), PHASES, 0, "flight", 0.0) == 1
    assert next_phase(TrackerOptions(early_liftoff=0.01), PHASES, 0, "flight", 0.189) is None
    assert next_phase(TrackerOptions(early_liftoff=0.01), PHASES, 0, "flight", 0.191) == 1
    assert next_phase(TrackerOptions(early_liftoff=0.01), PHASES, 2, "flight", 0.019) is None
    assert next_phase(TrackerOptions(early_liftoff=0.01), PHASES, 2, "flight", 0.021) == 3
    for bad in (-0.1, float("inf"), "30 ms", True):
        with pytest.raises(ConfigError, match="tracker.early_liftoff"):
            TrackerOptions(early_liftoff=bad)


@pytest.mark.parametrize("cls", [PhaseTracker, CompiledTracker])
def test_both_trackers_keep_the_stance_law_through_a_hop(cls):
    """The trackers' own ``_advance`` on a stub holding the phase table: a hop at 40 ms of the
    push keeps the push (off-nominal), the toe's return is nominal again, and the lift-off
    at 180 ms (20 ms before the reference one) switches to flight1 with its clock starting
    there."""
    me = SimpleNamespace(ref=SimpleNamespace(phases=PHASES), opts=TrackerOptions(), idx=0,
                         t_switch=None, switch_times=[], off_nominal_calls=0)
    off = []
    for t, mode in ((0.0, "R:floor"), (0.04, "flight"), (0.041, "R:floor"), (0.18, "flight")):
        off.append(cls._advance(me, t, mode))
    assert me.idx == 1 and me.switch_times == [("flight1", 0.18)] and me.t_switch == 0.18
    if cls is CompiledTracker:  # returns whether the call is off-nominal
        assert off == [False, True, False, False]
    else:  # counts the off-nominal calls
        assert me.off_nominal_calls == 1
