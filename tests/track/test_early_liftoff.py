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


def _switch(opts, idx, mode, s, hopping=False):
    return next_phase(opts, PHASES, idx, mode, s, hopping)


@pytest.mark.parametrize("s, want", [(0.0, (None, True)), (0.1, (None, True)),
                                     (0.169, (None, True)), (0.171, (1, False)),
                                     (0.19, (1, False)), (0.25, (1, False))])
def test_a_liftoff_more_than_30_ms_before_the_reference_one_is_a_hop(s, want):
    assert _switch(TrackerOptions(), 0, "flight", s) == want


def test_a_hop_lasts_until_the_toe_is_back_or_a_later_contact_is_made():
    opts = TrackerOptions()
    assert _switch(opts, 0, "flight", 0.19, hopping=True) == (None, True)  # still the hop
    assert _switch(opts, 0, "flight", 0.5, hopping=True) == (None, True)
    assert _switch(opts, 0, "R:floor", 0.19, hopping=True) == (None, False)  # back: over
    assert _switch(opts, 0, "R:wall", 0.3, hopping=True) == (2, False)  # reached the wall
    assert _switch(opts, 0, "F:floor+R:floor", 0.1, hopping=True) == (None, True)  # off-nominal


def test_a_short_kick_switches_at_any_liftoff():
    assert _switch(TrackerOptions(), 2, "flight", 0.0) == (3, False)  # 30 ms: the window


def test_touchdowns_and_skipped_flights_switch_at_any_time():
    opts = TrackerOptions()
    assert _switch(opts, 1, "R:wall", 0.001) == (2, False)  # an early touchdown is real
    assert _switch(opts, 0, "R:wall", 0.01) == (2, False)  # flight1 skipped
    assert _switch(opts, 0, "F:roof", 0.15) == (None, False)  # two phases ahead: no
    assert _switch(opts, 3, "F:roof", 0.0) == (4, False)
    assert _switch(opts, 3, "flight", 0.0) == (None, False)  # the current mode


def test_the_window_is_an_option():
    assert _switch(TrackerOptions(early_liftoff=None), 0, "flight", 0.0) == (1, False)
    assert _switch(TrackerOptions(early_liftoff=0.01), 0, "flight", 0.189) == (None, True)
    assert _switch(TrackerOptions(early_liftoff=0.01), 0, "flight", 0.191) == (1, False)
    assert _switch(TrackerOptions(early_liftoff=0.01), 2, "flight", 0.019) == (None, True)
    assert _switch(TrackerOptions(early_liftoff=0.01), 2, "flight", 0.021) == (3, False)
    for bad in (-0.1, float("inf"), "30 ms", True):
        with pytest.raises(ConfigError, match="tracker.early_liftoff"):
            TrackerOptions(early_liftoff=bad)


@pytest.mark.parametrize("cls", [PhaseTracker, CompiledTracker])
def test_both_trackers_keep_the_stance_law_through_a_hop(cls):
    """The trackers' own ``_advance`` on a stub holding the phase table: a hop at 40 ms of the
    push keeps the push (off-nominal) even when it lasts past 170 ms, the toe's return is
    nominal again, and a lift-off at 180 ms (20 ms before the reference one) switches to
    flight1 with its clock starting there."""
    me = SimpleNamespace(ref=SimpleNamespace(phases=PHASES), opts=TrackerOptions(), idx=0,
                         t_switch=None, switch_times=[], off_nominal_calls=0, hopping=False)
    off = []
    for t, mode in ((0.0, "R:floor"), (0.04, "flight"), (0.175, "flight"), (0.176, "R:floor"),
                    (0.18, "flight")):
        off.append(cls._advance(me, t, mode))
    assert me.idx == 1 and me.switch_times == [("flight1", 0.18)] and me.t_switch == 0.18
    assert not me.hopping
    if cls is CompiledTracker:  # returns whether the call is off-nominal
        assert off == [False, True, True, False, False]
    else:  # counts the off-nominal calls
        assert me.off_nominal_calls == 2
