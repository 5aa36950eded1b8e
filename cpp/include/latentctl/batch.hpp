#pragma once
/// \file batch.hpp
/// The batch entry points of the core (Pinocchio's algorithm/parallel pattern): N states in row-major arrays,
/// split over latentctl's threads, each thread with its own KinematicsData. The bindings only convert arrays
/// and release the GIL; every loop over states lives here.
///
/// A state input is a pointer and a stride: stride 0 broadcasts one row to every state.

#include "latentctl/feasible_region.hpp"
#include "latentctl/parallel.hpp"
#include "latentctl/stability.hpp"

namespace latentctl {

/// A read-only row-major array of N rows with `stride` entries between rows (0: one row for all).
struct Rows {
  const double* data = nullptr;
  long stride = 0;
  const double* row(long i) const { return data + stride * i; }
  bool given() const { return data != nullptr; }
};

/// N states: joint angles (nq per row), gravity (3), contact flags (4), and optionally each foot's surface
/// (normals 12, friction 4; absent: the ground normal to gravity and the oracle's mu) and the state's motion:
/// v and a (6 + nq each; one absent: zero; both: at rest), or the centroidal form's com_acceleration and
/// angular_momentum_rate (3 each; one absent: zero), never both forms.
struct StateRows {
  long n = 0;
  Rows q, g_b;
  const bool* contacts = nullptr;
  long contacts_stride = 0;
  Rows normals, friction;
  Rows v, a, com_acceleration, angular_momentum_rate;

  std::array<bool, kNumLegs> contactsAt(long i) const {
    const bool* c = contacts + contacts_stride * i;
    return {c[0], c[1], c[2], c[3]};
  }
};

/// Whether state rows carry surfaces, and the surfaces of state i (defaults filled in: the ground normal to
/// its gravity, the oracle's mu `friction`).
bool hasSurfaces(const StateRows& s);
ContactSurfaces surfacesAt(const StateRows& s, long i, double friction);

/// Whether the rows carry a motion (either form). \throws std::invalid_argument when they carry both forms.
bool hasMotion(const StateRows& s);
/// The motion of state i (hasMotion), the centroidal form resolved by centroidalMotion.
Motion motionAt(const RobotModel& model, const StateRows& s, long i, DynamicsData& data);

/// Run f(data, i) for i in [0, n) on latentctl's threads, one KinematicsData per thread. `min_chunk` as in
/// parallelFor (n: serially, for solvers that are not thread-safe).
template <class F>
void forEachState(const RobotModel& model, long n, F&& f, long min_chunk = 64) {
  parallelFor(n, [&](long begin, long end) {
    KinematicsData data(model);
    for (long i = begin; i < end; ++i) f(data, i);
  }, min_chunk);
}

/// Writable outputs of checkBatch, each N rows (gradient arrays only with CheckOptions::gradient, margin_*
/// ones only with ::margin too).
struct CheckRows {
  bool* stable = nullptr;
  int* status = nullptr;
  int* iterations = nullptr;
  double *margin = nullptr, *depth = nullptr, *violation = nullptr;
  double *forces = nullptr, *torques = nullptr;  ///< 12 and nq per row
  struct Gradient {
    double *q = nullptr, *g_b = nullptr, *com = nullptr;  ///< nq, 3, 3 per row
    double *v = nullptr, *a = nullptr;                    ///< 6 + nq per row, with a motion
    bool* degenerate = nullptr;
  } depth_gradient, margin_gradient;
};

/// StabilityOracle::check of every state. \throws std::invalid_argument for bad surfaces (naming the foot).
void checkBatch(const StabilityOracle& oracle, const StateRows& states, const CheckOptions& options,
                const CheckRows& out);

/// StabilityOracle::balanceForces of every state (with its motion, when the rows carry one): forces (12 per
/// row) [N], torques (nq per row) [N m].
void balanceForcesBatch(const StabilityOracle& oracle, const StateRows& states, double* forces, double* torques);

/// Signed distance [m] of each CoM's projection along gravity to its support polygon shrunk by `shrink`
/// (in [0, 1)); `com` (3 per row) replaces the CoM computed from q when given.
void supportMarginBatch(const RobotModel& model, const StateRows& states, double shrink, Rows com, double* out);

}  // namespace latentctl
