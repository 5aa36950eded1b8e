"""Self-collision with Pinocchio + coal, SRDF-disabled pairs removed."""

from __future__ import annotations


import numpy as np
import pytest

import latentctl

from helpers import random_configurations


def test_pairs_after_srdf(anymal_b):
    assert anymal_b.collision.num_pairs == 514  # docs/design.md#robots: 41 primitives, 514 pairs after the SRDF


def test_standing_is_collision_free(robot):
    assert robot.self_collision(robot.standing) is False


def test_crossed_legs_collide(anymal_b):
    q = anymal_b.standing.copy()
    q[0], q[6] = -0.9, 0.9  # both front legs swung inwards: the feet/shanks meet under the body
    assert anymal_b.self_collision(q)
    pairs = anymal_b.collision.colliding_pairs(q)
    assert pairs and all(("LF" in a + b) or ("RF" in a + b) for a, b in pairs)


def test_random_configurations_often_collide():
    anymal_b = latentctl.load_robot("anymal_b", limits="urdf")
    q = random_configurations(anymal_b, 200, seed=4)
    hits = anymal_b.self_collision(q)
    assert hits.shape == (200,) and hits.dtype == bool
    assert 0.5 < hits.mean() < 1.0  # docs/design.md#robots: most collide within the URDF limits (424 of 500)


@pytest.mark.parametrize("name", ["anymal_b", "solo12", "a1"])
def test_batch_check_agrees_with_the_pair_loop(name):
    """The batch check (Pinocchio's broad phase on the core's threads) against every pair one configuration at
    a time, on configurations of which a fair share collide; a robot without an SRDF too (the toy's pairs are
    removed from the geometry model, which the batch must honour)."""
    robot = latentctl.load_robot(name, limits="urdf")
    q = random_configurations(robot, 600, seed=11)
    batch = robot.self_collision(q)
    loop = np.array([robot.collision.check(qi) for qi in q])
    assert 0.05 < loop.mean() < 0.95
    np.testing.assert_array_equal(batch, loop)


def test_batch_check_without_an_srdf(anymal_b):
    """ANYmal B's URDF without its SRDF: the pairs removed at load (adjacent, touching at standing) stay out."""
    bare = latentctl.load_robot(anymal_b.urdf_path, standing=anymal_b.standing)
    q = random_configurations(anymal_b, 400, seed=3)
    loop = np.array([bare.collision.check(qi) for qi in q])
    assert 0.05 < loop.mean() < 0.95
    np.testing.assert_array_equal(bare.self_collision(q), loop)


def test_a_batch_check_leaves_openmps_thread_count(anymal_b):
    """Pinocchio's parallel check sets OpenMP's process-wide thread count to the core's threads; torch shares that
    runtime, so a process that chose one thread for training found two after a check (10-20x slower on a busy
    2-core machine). The batch check puts the count back."""
    from threadpoolctl import threadpool_info, threadpool_limits

    def openmp_threads() -> list[int]:
        return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "openmp"]

    before = latentctl.num_threads()
    latentctl.set_num_threads(2)
    try:
        with threadpool_limits(limits=1, user_api="openmp"):
            if not openmp_threads():
                pytest.skip("this Pinocchio runs its batch check without OpenMP: no thread count to leak")
            anymal_b.self_collision(random_configurations(anymal_b, 200, seed=5))
            assert openmp_threads() and set(openmp_threads()) == {1}
    finally:
        latentctl.set_num_threads(before)
