"""Bad input to the core: ValueError with a message naming the argument and the expected shape."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.parametrize("method", ["foot_positions", "center_of_mass", "foot_jacobians", "com_jacobian"])
@pytest.mark.parametrize("shape", [(11,), (3, 13), (2, 3, 12), ()])
def test_wrong_shape(anymal_b, method, shape):
    with pytest.raises(ValueError, match=r"q: expected shape \(12,\) or \(N, 12\), got"):
        getattr(anymal_b, method)(np.zeros(shape))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite(anymal_b, bad):
    q = np.zeros((4, 12))
    q[2, 5] = bad
    with pytest.raises(ValueError, match="q: contains NaN or infinite values"):
        anymal_b.foot_positions(q)
    with pytest.raises(ValueError, match="g_b: contains NaN"):
        anymal_b.gravity_torques(np.zeros(12), [0, 0, bad])


def test_not_numeric(anymal_b):
    with pytest.raises(ValueError, match="q: expected an array of floats"):
        anymal_b.foot_positions("standing")


def test_gravity_shapes(anymal_b):
    with pytest.raises(ValueError, match=r"g_b: expected shape \(3,\)"):
        anymal_b.gravity_torques(np.zeros(12), [0, -9.81])
    with pytest.raises(ValueError, match="batch sizes differ: q has 4 rows, g_b has 3"):
        anymal_b.gravity_torques(np.zeros((4, 12)), np.zeros((3, 3)))


def test_ik_shapes(anymal_b):
    with pytest.raises(ValueError, match=r"feet: expected shape \(4, 3\)"):
        anymal_b.inverse_kinematics(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="tolerance must be positive"):
        anymal_b.inverse_kinematics(np.zeros((4, 3)), tolerance=0.0)


def test_collision_input(anymal_b):
    with pytest.raises(ValueError, match=r"q: expected shape \(12,\)"):
        anymal_b.self_collision(np.zeros(5))
    with pytest.raises(ValueError, match="NaN"):
        anymal_b.self_collision(np.full(12, np.nan))


def test_integer_input_is_accepted(anymal_b):
    np.testing.assert_allclose(anymal_b.foot_positions(np.zeros(12, dtype=int)), anymal_b.foot_positions(np.zeros(12)))


def test_every_array_layout_gives_the_same_answer(anymal_b):
    """An argument that already is a C-contiguous array of the right dtype is borrowed, any other is converted:
    lists, strided views, Fortran order, integer or float contact flags all give the contiguous answer."""
    import latentctl
    from helpers import random_static_states

    q, g, c = random_static_states(anymal_b, 40, seed=21)
    oracle = latentctl.StabilityOracle(anymal_b)
    want = oracle.check_batch(q, g, c, False, False)
    labels = [oracle.label(q[i], g[i], c[i]) for i in range(len(q))]
    assert labels == list(want["stable"]) and 0 < sum(labels) < len(q)
    wide = np.zeros((len(q), 24))
    wide[:, ::2] = q                                                  # a strided view of the same values
    for qq, gg, cc in [(wide[:, ::2], g, c), (np.asfortranarray(q), np.asfortranarray(g), c.astype(int)),
                       (q.tolist(), g.tolist(), c.astype(float))]:
        got = oracle.check_batch(qq, gg, cc, False, False)
        np.testing.assert_array_equal(got["stable"], want["stable"])
        np.testing.assert_array_equal(got["depth"], want["depth"])
    for i in range(len(q)):
        assert oracle.label(wide[i, ::2], list(g[i]), c[i].astype(np.int8)) == labels[i]
        assert oracle.label(q[i].tolist(), g[i].tolist(), c[i].tolist()) == labels[i]
    np.testing.assert_array_equal(anymal_b.foot_positions(wide[:, ::2]), anymal_b.foot_positions(q))
