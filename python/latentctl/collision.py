"""Self-collision checking with Pinocchio and coal (the C++ core has no geometry).

Uses the URDF's collision geometries (primitives for the ANYmal "simple" descriptions), all pairs minus
those the SRDF disables; without an SRDF, minus the pairs of adjacent links (`SelfCollision.exclusions`
says which). Self-collision does not depend on the base pose, so a fixed-base model is used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from latentctl.robots import Robot


BATCH_MIN = 64  # configurations from which a check runs in C++ on the core's threads (fewer: one by one)


class SelfCollision:
    """Checks joint configurations of ``robot`` for self-collision."""

    def __init__(self, robot: "Robot") -> None:
        import pinocchio as pin

        self._pin = pin
        self.model = pin.buildModelFromUrdf(str(robot.urdf_path))
        if list(self.model.names)[1:] != list(robot.joint_names):
            raise ValueError("Pinocchio and latentctl disagree on the joint order: "
                             f"{list(self.model.names)[1:]} vs {robot.joint_names}")
        self.geom = pin.buildGeomFromUrdf(self.model, str(robot.urdf_path), pin.COLLISION,
                                          package_dirs=list(robot.package_dirs))
        self.geom.addAllCollisionPairs()
        if robot.srdf_path is not None:
            pin.removeCollisionPairs(self.model, self.geom, str(robot.srdf_path))
            self.exclusions = "the pairs the SRDF disables"
        else:  # adjacent links always touch at their joint: without an SRDF, leave their pairs out
            parent = self.model.parents
            for k in reversed(range(len(self.geom.collisionPairs))):
                pair = self.geom.collisionPairs[k]
                a, b = (self.geom.geometryObjects[i].parentJoint for i in (pair.first, pair.second))
                if a == b or parent[a] == b or parent[b] == a:
                    self.geom.removeCollisionPair(pair)
            self.exclusions = "no SRDF: the pairs of adjacent links (and of one link's own geometries)"
        self._pool = None  # the batch checker's, built on first use (it copies the pairs as they are then)
        self._pool_threads = 0
        self.data = self.model.createData()
        self.geom_data = pin.GeometryData(self.geom)
        self.nq = robot.nq
        if robot.srdf_path is None and "standing" in robot.reference_configurations:
            # and, as an SRDF generator would, the pairs already touching at the standing pose (ANYmal's thigh
            # protectors overlap its base there)
            touching = self.colliding_pairs(robot.standing)
            for pair in list(self.geom.collisionPairs):
                names = (self.geom.geometryObjects[pair.first].name, self.geom.geometryObjects[pair.second].name)
                if names in touching:
                    self.geom.removeCollisionPair(pair)
            self.geom_data = pin.GeometryData(self.geom)
            self.exclusions += f", and the {len(touching)} pairs touching at the standing pose"

    @property
    def num_pairs(self) -> int:
        """Number of geometry pairs checked."""
        return len(self.geom.collisionPairs)

    def colliding_pairs(self, q: np.ndarray) -> list[tuple[str, str]]:
        """Names of the geometry pairs in collision at q (nq,)."""
        self._compute(np.asarray(q, dtype=float), stop_at_first=False)
        out = []
        for k, pair in enumerate(self.geom.collisionPairs):
            if self.geom_data.collisionResults[k].isCollision():
                out.append((self.geom.geometryObjects[pair.first].name, self.geom.geometryObjects[pair.second].name))
        return out

    def check(self, q: np.ndarray) -> np.ndarray | bool:
        """q (nq,) -> bool; q (N, nq) -> (N,) bool: True where the configuration self-collides."""
        q = np.asarray(q, dtype=float)
        if q.ndim not in (1, 2) or q.shape[-1] != self.nq:
            raise ValueError(f"q: expected shape ({self.nq},) or (N, {self.nq}), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("q: contains NaN or infinite values")
        if q.ndim == 1:
            return self._compute(q, stop_at_first=True)
        if len(q) < BATCH_MIN:
            return np.array([self._compute(qi, stop_at_first=True) for qi in q], dtype=bool)
        return self._batch(q)

    def _batch(self, q: np.ndarray) -> np.ndarray:
        """The configurations (N, nq) checked in C++ on latentctl's threads, through Pinocchio's broad phase
        (a dynamic AABB tree: only the pairs whose bounding boxes overlap reach the narrow phase). The same
        pairs as `_compute` (the geometry model's pairs); tests/test_collision.py holds the two equal."""
        import latentctl

        threads = latentctl.num_threads()
        if self._pool is None or self._pool_threads != threads:
            self._pool = self._pin.BroadPhaseManagerPool_DynamicAABBTreeCollisionManager(self.model, self.geom, threads)
            self._pool_threads = threads
        from threadpoolctl import threadpool_limits

        # Pinocchio sets OpenMP's process-wide thread count to `threads` and leaves it there: torch shares that
        # runtime, and after one check a process that had chosen one torch thread ran on two (10-20x slower
        # training on a busy 2-core machine). The context puts the count back.
        with threadpool_limits(limits=threads, user_api="openmp"):
            hits = self._pin.computeCollisionsInParallel(threads, self._pool, np.asfortranarray(q.T), True)
        return np.asarray(hits, dtype=bool)

    def _compute(self, q: np.ndarray, stop_at_first: bool) -> bool:
        return bool(self._pin.computeCollisions(self.model, self.data, self.geom, self.geom_data, q, stop_at_first))
