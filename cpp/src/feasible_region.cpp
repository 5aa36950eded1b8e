/// \file feasible_region.cpp
/// Iterative projection of the feasible region, support polygons and polygon geometry.

#include "latentctl/feasible_region.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "latentctl/dense_solvers.hpp"

namespace latentctl {

namespace {
double cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

double distanceToSegment(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

Polygon toPolygon(const std::vector<Eigen::Vector2d>& pts) {
  Polygon P(pts.size(), 2);
  for (size_t i = 0; i < pts.size(); ++i) P.row(i) = pts[i].transpose();
  return P;
}
}  // namespace

FeasibleRegion feasibleRegion(const StaticsProblem& p, const Eigen::Vector3d& com, double tolerance, int max_vertices) {
  FeasibleRegion region;
  region.com = projectToGround(com, p.frame);
  const BalanceNullspace e = eliminateBalance(p);
  const Eigen::Index d = e.N.cols();
  const bool balance_possible = p.num_contacts > 0 && e.residual <= 1e-9 * std::max(1.0, p.b_eq.norm());
  // Rows over y; the CoM offset (a, b) = P (x0 + N y) are the last two entries of x.
  const Eigen::MatrixXd At = p.A_in * e.N;
  const Eigen::VectorXd bt = p.b_in - p.A_in * e.x0;
  const Eigen::MatrixXd PN = e.N.bottomRows(2);

  Eigen::VectorXd x;  // the lifted solution of the last support query
  auto support = [&](const Eigen::Vector2d& dir, Eigen::Vector2d& point) -> bool {
    ++region.lp_calls;
    const LpResult lp = solveLp(-PN.transpose() * dir, At, bt, 1e-9, 500, kHeldRhs);
    if (lp.status != SolverStatus::kOptimal) return false;
    x = e.x0 + e.N * lp.y;
    point = region.com + x.tail<2>();
    return true;
  };

  std::vector<Eigen::Vector2d> verts;
  std::vector<Eigen::VectorXd>& lifted = region.lifted;
  if (balance_possible && p.constant_violation == 0.0 && d > 0) {
    for (int k = 0; k < 3; ++k) {
      const double a = 2.0 * M_PI * k / 3.0;
      Eigen::Vector2d v;
      if (!support(Eigen::Vector2d(std::cos(a), std::sin(a)), v)) {
        region.complete = k > 0;  // infeasible at the first query: an empty region, not a failure
        verts.clear();
        lifted.clear();
        break;
      }
      if (verts.empty() || (v - verts.back()).norm() > 1e-9) {
        verts.push_back(v);
        lifted.push_back(x);
      }
    }
    if (verts.size() == 3 && (verts[2] - verts[0]).norm() <= 1e-9) {
      verts.pop_back();
      lifted.pop_back();
    }
    // Refine each edge (i, i+1) by its outward normal; with two vertices (a thin region) the two edges
    // are the segment's two sides, so refinement starts from the segment instead of giving up.
    if (verts.size() >= 2) {
      std::vector<char> final_edge(verts.size(), 0);
      size_t i = 0;
      while (static_cast<int>(verts.size()) < max_vertices) {
        size_t pending = 0;
        while (pending < verts.size() && final_edge[(i + pending) % verts.size()]) ++pending;
        if (pending == verts.size()) break;
        i = (i + pending) % verts.size();
        const Eigen::Vector2d a = verts[i], b = verts[(i + 1) % verts.size()];
        Eigen::Vector2d normal(b.y() - a.y(), a.x() - b.x());
        if (normal.norm() < 1e-12) {
          final_edge[i] = 1;
          continue;
        }
        normal.normalize();
        Eigen::Vector2d v;
        if (!support(normal, v)) {
          region.complete = false;
          break;
        }
        if (normal.dot(v - a) < tolerance) {
          final_edge[i] = 1;
        } else {
          verts.insert(verts.begin() + i + 1, v);
          lifted.insert(lifted.begin() + i + 1, x);
          final_edge.insert(final_edge.begin() + i + 1, 0);
        }
      }
      if (static_cast<int>(verts.size()) >= max_vertices) region.complete = false;
    }
  }
  region.vertices = toPolygon(verts);
  region.margin = verts.empty() ? -std::numeric_limits<double>::infinity() : signedDistance(region.vertices, region.com);
  return region;
}

double signedDistance(const Polygon& poly, const Eigen::Vector2d& pt) {
  const Eigen::Index n = poly.rows();
  if (n == 0) return -std::numeric_limits<double>::infinity();
  if (n == 1) return -(pt - poly.row(0).transpose()).norm();
  double edge_distance = std::numeric_limits<double>::infinity();
  bool inside = n >= 3;
  double inner = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector2d a = poly.row(i).transpose(), b = poly.row((i + 1) % n).transpose();
    edge_distance = std::min(edge_distance, distanceToSegment(pt, a, b));
    const double len = (b - a).norm();
    if (len > 0.0) {
      const double c = cross2(b - a, pt - a) / len;  // > 0 left of the edge (inside for CCW)
      inside = inside && c >= 0.0;
      inner = std::min(inner, c);
    }
  }
  return inside ? inner : -edge_distance;
}

double signedDistanceChecked(const Polygon& poly, const Eigen::Vector2d& pt) {
  if (!pt.allFinite()) throw std::invalid_argument("point: expected finite coordinates");
  if (!poly.allFinite()) throw std::invalid_argument("polygon: expected finite vertices");
  double twice_area = 0.0;
  for (Eigen::Index i = 0; i < poly.rows(); ++i) {
    const Eigen::Index j = (i + 1) % poly.rows();
    twice_area += poly(i, 0) * poly(j, 1) - poly(j, 0) * poly(i, 1);
  }
  if (twice_area >= 0.0) return signedDistance(poly, pt);
  return signedDistance(poly.colwise().reverse(), pt);  // clockwise: the same polygon, counter-clockwise
}

Polygon supportPolygon(const Matrix43& feet, const std::array<bool, kNumLegs>& contacts, const GroundFrame& frame) {
  std::vector<Eigen::Vector2d> pts;
  for (int i = 0; i < kNumLegs; ++i)
    if (contacts[i]) pts.push_back(projectToGround(feet.row(i).transpose(), frame));
  std::sort(pts.begin(), pts.end(), [](const auto& a, const auto& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  if (pts.size() <= 2) return toPolygon(pts);
  // Andrew's monotone chain.
  std::vector<Eigen::Vector2d> hull(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && cross2(hull[k - 1] - hull[k - 2], pts[i] - hull[k - 2]) <= 0) --k;
    hull[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i-- > 0;) {
    while (k >= t && cross2(hull[k - 1] - hull[k - 2], pts[i] - hull[k - 2]) <= 0) --k;
    hull[k++] = pts[i];
  }
  hull.resize(k - 1);
  return toPolygon(hull);
}

Polygon shrinkPolygon(const Polygon& poly, double fraction) {
  const Eigen::Index n = poly.rows();
  if (n < 3) return poly;
  double area2 = 0.0;
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector2d a = poly.row(i).transpose(), b = poly.row((i + 1) % n).transpose();
    const double w = cross2(a, b);
    area2 += w;
    c += w * (a + b);
  }
  c /= 3.0 * area2;
  const double s = std::sqrt(std::max(0.0, 1.0 - fraction));
  Polygon out = poly;
  for (Eigen::Index i = 0; i < n; ++i) out.row(i) = (c + s * (poly.row(i).transpose() - c)).transpose();
  return out;
}

}  // namespace latentctl
