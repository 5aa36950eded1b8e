#pragma once
/// \file feasible_region.hpp
/// The feasible region (Orsolino et al.): CoM positions, projected along g_b on the ground plane, for
/// which the statics problem is feasible with the Jacobians and gravity torques frozen at q. Computed as
/// a polygon by iterative projection (Bretl & Lall): LPs maximising a direction of the CoM projection,
/// each edge refined until the support point in its normal direction lies within `tolerance` of it.
/// Also the support polygon and its area-shrink (Table I). 2-D points are in ground-plane coordinates
/// (p . t1, p . t2) [m] of the GroundFrame of g_b.

#include <vector>

#include "latentctl/statics.hpp"

namespace latentctl {

using Polygon = Eigen::Matrix<double, Eigen::Dynamic, 2>;  ///< vertices, counter-clockwise [m]

struct FeasibleRegion {
  Polygon vertices;          ///< empty when no CoM position is feasible
  /// The LP solution behind each vertex: forces and CoM offset (a, b), the problem's variables x.
  std::vector<Eigen::VectorXd> lifted;
  Eigen::Vector2d com;       ///< the state's CoM projection [m]
  double margin = 0.0;       ///< signed distance of `com` to the region's boundary, > 0 inside [m]
  int lp_calls = 0;
  bool complete = true;      ///< false if an LP failed or the vertex limit was hit
};

/// Iterative projection on a problem built with com_free = true (linearised cone).
FeasibleRegion feasibleRegion(const StaticsProblem& problem, const Eigen::Vector3d& com, double tolerance = 1e-4,
                              int max_vertices = 128);

/// Signed distance from `point` to a convex CCW polygon (or segment, or point): > 0 inside [m].
double signedDistance(const Polygon& polygon, const Eigen::Vector2d& point);
/// signedDistance for any polygon a user gives: finite coordinates checked (std::invalid_argument), a
/// clockwise polygon taken counter-clockwise.
double signedDistanceChecked(const Polygon& polygon, const Eigen::Vector2d& point);

/// Convex hull (CCW) of the contact feet projected along g_b.
Polygon supportPolygon(const Matrix43& feet, const std::array<bool, kNumLegs>& contacts, const GroundFrame& frame);

/// The polygon scaled about its area centroid so that its area becomes (1 - fraction) of the original.
Polygon shrinkPolygon(const Polygon& polygon, double fraction);

/// Ground-plane coordinates of a base-frame point.
inline Eigen::Vector2d projectToGround(const Eigen::Vector3d& p, const GroundFrame& f) {
  return Eigen::Vector2d(p.dot(f.t1), p.dot(f.t2));
}

}  // namespace latentctl
