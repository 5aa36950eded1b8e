"""The Gait object (latentctl.gait, docs/design.md#gait): the crawl's stances, labels and footholds as the paper
defines them; trot, pace and bound schedules; bad gaits refused."""

from __future__ import annotations

import numpy as np
import pytest

from latentctl import gait
from latentctl.gait import CRAWL, LEGS, Gait


def _crawl_by_hand(stance: int, L: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's crawl written out (docs/design-learning.md#dataset): contacts, label, footholds of `stance`."""
    footfall = [LEGS.index(n) for n in ("LH", "LF", "RH", "RF")]
    k, swing = stance // 2, stance % 2 == 1
    contacts = np.ones(4, dtype=bool)
    label = np.zeros(4)
    label[k] = 1
    if swing:
        contacts[footfall[k]] = False
        label[(k + 1) % 4] = 1

    def down(k: int) -> np.ndarray:
        off = np.zeros(4)
        for j in range(4):   # about to swing rearmost ... landed last frontmost
            off[footfall[(k + j) % 4]] = (-3 + 2 * j) * L / 8
        return off

    feet = down(k) if not swing else 0.5 * (down(k) + down(k + 1))
    if swing:
        feet[footfall[k]] = -3 * L / 8 + L / 2
    return contacts, label, feet


@pytest.mark.parametrize("L", [0.12, 0.0589, 0.31])
def test_the_crawl_is_the_papers(L):
    assert CRAWL.num_stances == 8 and CRAWL.label_width == 4 and CRAWL.alternating
    assert [LEGS[f] for f in CRAWL.footfall] == ["LH", "LF", "RH", "RF"]
    for s in range(8):
        contacts, label, feet = _crawl_by_hand(s, L)
        np.testing.assert_array_equal(CRAWL.contacts(s), contacts)
        np.testing.assert_array_equal(CRAWL.stance_label(s), label)
        np.testing.assert_array_equal(CRAWL.foothold_offsets(s, L), feet)   # bit for bit: datasets keep their bytes
        assert CRAWL.swing_foot(s) == (-1 if s % 2 == 0 else CRAWL.footfall[s // 2])


def test_crawl_schedule_at_the_walks_pace():
    """One stance transition per 2 s window: stance w holds from w - 1/2 to w + 1/2 windows (the planner switches
    the planned stance halfway through each window)."""
    t = np.arange(0, 16, 0.25) + 0.125
    expected = np.stack([CRAWL.contacts(int(np.floor(ti / 2 + 0.5)) % 8) for ti in t])
    np.testing.assert_array_equal(CRAWL.contacts_at(t), expected)
    assert CRAWL.contacts_at(16.0 + 3.0).tolist() == CRAWL.contacts_at(3.0).tolist()   # periodic


@pytest.mark.parametrize("make, pairs", [(gait.trot, [("LF", "RH"), ("RF", "LH")]),
                                         (gait.pace, [("LF", "LH"), ("RF", "RH")]),
                                         (gait.bound, [("LF", "RF"), ("LH", "RH")])])
def test_two_beat_gaits_drive_a_contact_schedule(make, pairs):
    g = make(cycle=0.8, duty=0.625)
    sched = g.schedule(0.8, 1000.0)            # 801 samples over one cycle
    assert sched.shape == (801, 4)
    idx = [[LEGS.index(n) for n in pair] for pair in pairs]
    for a, b in idx:   # each pair moves together and stands duty of the cycle
        np.testing.assert_array_equal(sched[:, a], sched[:, b])
        assert sched[:-1, a].mean() == pytest.approx(0.625, abs=2e-3)
    (a, _), (b, _) = idx
    np.testing.assert_array_equal(np.roll(sched[:-1, a], 400), sched[:-1, b])   # half a cycle apart
    assert not (~sched[:, idx[0][0]] & ~sched[:, idx[1][0]]).any()              # never both pairs in the air
    # four stances: a pair swinging, all down, the other pair swinging, all down
    assert g.num_stances == 4 and [int(g.contacts(s).sum()) for s in range(4)] == [2, 4, 2, 4]
    assert not g.alternating and g.label_width == 4
    np.testing.assert_array_equal(g.stance_labels(np.arange(4)), np.eye(4))
    assert set(g.swing_feet(0)) == set(idx[0])
    with pytest.raises(ValueError, match="2 feet swing"):
        g.swing_foot(0)


def test_swing_phase():
    g = gait.trot(cycle=1.0, duty=0.5)
    u = g.swing_phase(np.array([0.0, 0.25, 0.75]))
    np.testing.assert_allclose(u[:, 0], [0.0, 0.5, np.nan])            # LF swings in [0, 0.5)
    np.testing.assert_allclose(u[:, 1], [np.nan, np.nan, 0.5])         # LH in [0.5, 1)


def test_footholds_of_a_trot_follow_the_body():
    """A stance foot lands L D/2 ahead and lifts L D/2 behind; mid-stance it is at its standing place."""
    g = gait.trot(cycle=1.0, duty=0.5)
    L = 0.2
    off = g.foothold_offsets(0, L)                    # LF, RH swing (mid-swing), RF, LH mid-stance
    np.testing.assert_allclose(off[[LEGS.index("RF"), LEGS.index("LH")]], 0.0, atol=1e-15)


@pytest.mark.parametrize("kwargs, match", [
    ({"offsets": (0, 0.5, 0.5)}, "4 phases"), ({"offsets": (0, 0.5, 1.0, 0)}, r"\[0, 1\)"),
    ({"duty": 0.0}, "duty"), ({"duty": float("nan")}, "duty"), ({"cycle": -1.0}, "cycle")])
def test_bad_gaits_are_refused(kwargs, match):
    args = {"name": "x", "offsets": (0, 0.5, 0.5, 0), "duty": 0.6, "cycle": 0.7} | kwargs
    with pytest.raises(ValueError, match=match):
        Gait(**args)
    with pytest.raises(ValueError, match="unknown gait 'gallop'"):
        gait.gait_from_name("gallop")


def test_standing_gait_has_one_stance():
    g = Gait("stand", (0, 0, 0, 0), 1.0, 1.0)
    assert g.num_stances == 1 and g.contacts(0).all() and g.schedule(1.0, 10).all()


def test_a_gait_reads_in_time_as_the_controller_asks():
    from latentctl.gait import trot

    g = trot()
    t = np.linspace(0.0, 2.0, 301)
    np.testing.assert_array_equal(g.swing_progress(t), g.swing_phase(t / g.cycle))
    assert g.stance_time() == pytest.approx(0.42) and g.swing_time(1.3) == pytest.approx(0.28)
    assert g.contacts_at_phase(g.all_down_phase()).all()


def test_a_sequence_switches_gaits_where_all_four_feet_stand():
    from latentctl.gait import GaitSequence, Segment, crawl, parse_sequence, trot

    seq = parse_sequence("crawl:2:0.1:2,trot:0.7:0.5:3,crawl:2:0.1:1")
    assert [s.gait.name for s in seq.segments] == ["crawl", "trot", "crawl"]
    np.testing.assert_allclose(seq.starts, [0.0, 4.0, 6.1, 8.1])
    assert seq.cycle == pytest.approx(8.1)
    for switch in seq.starts[1:-1]:
        around = seq.contacts_at(switch + np.array([-0.02, 0.0, 0.02]))
        assert around.all()                                   # all four feet down either side of each switch
    # inside a segment the schedule is its gait's, from the middle of its first all-feet-down stance
    g = trot()
    t = 4.0 + np.linspace(0.0, 2.09, 200)
    np.testing.assert_array_equal(seq.contacts_at(t), g.contacts_at_phase((t - 4.0) / 0.7 + g.all_down_phase()))
    assert seq.stance_time(5.0) == pytest.approx(g.stance_time()) and seq.swing_time(1.0) == pytest.approx(0.25)
    np.testing.assert_allclose(seq.speed_at([0.5, 5.0, 7.0, 100.0]), [0.1, 0.5, 0.1, 0.1])
    assert np.isnan(seq.swing_progress(0.0)).all()           # standing at the start
    assert seq.segment_at(-1.0) == 0 and seq.segment_at(9.0) == 2
    with pytest.raises(ValueError, match="GAIT:CYCLE:SPEED:CYCLES"):
        parse_sequence("crawl:2:0.1")
    with pytest.raises(ValueError, match="unknown gait"):
        parse_sequence("gallop:1:1:1")
    with pytest.raises(ValueError, match="whole number of cycles"):
        Segment(crawl(2.0), 1.5, 0.1)
    with pytest.raises(ValueError, match="at least one segment"):
        GaitSequence(())
    from latentctl.gait import pace

    with pytest.raises(ValueError, match="never has all four feet down"):
        GaitSequence((Segment(pace(duty=0.5), 1, 0.1),))
