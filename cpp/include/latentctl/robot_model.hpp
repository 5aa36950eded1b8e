#pragma once
/// \file robot_model.hpp
/// The fixed description of a legged robot: a tree of revolute joints hanging from a floating base, with
/// lumped link inertias, named foot frames and reference configurations. Everything is expressed in the
/// base frame; the base pose never enters (see docs/design.md#frames-and-state: only the gravity vector g_b
/// does).

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <map>
#include <string>
#include <vector>

namespace latentctl {

/// A revolute joint and the rigid body it moves (all links welded to it by fixed joints are lumped in).
struct Joint {
  std::string name;
  int parent = -1;                   ///< index of the parent joint, -1 for the base
  Eigen::Isometry3d placement;       ///< parent joint frame -> this joint frame at q = 0
  Eigen::Vector3d axis;              ///< unit rotation axis in this joint's frame
  double mass = 0.0;                 ///< lumped mass of the body [kg]
  Eigen::Vector3d com;               ///< lumped centre of mass in this joint's frame [m]
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Zero();  ///< lumped rotational inertia about this joint frame's origin [kg m^2]
  double lower = 0.0, upper = 0.0;   ///< position limits [rad]
  double effort = 0.0;               ///< effort limit from the URDF [N m]
  double velocity = 0.0;             ///< velocity limit from the URDF [rad/s]
};

/// A frame rigidly attached to a joint's body (or to the base, parent = -1).
struct Frame {
  std::string name;
  int parent = -1;
  Eigen::Isometry3d placement;       ///< parent joint frame -> this frame
};

/// Number of legs, and joints per leg, of the quadrupeds this package controls.
inline constexpr int kNumLegs = 4;
inline constexpr int kJointsPerLeg = 3;

/// Robot model built from a URDF (urdfdom) and optionally an SRDF (reference configurations).
///
/// Joint order is the depth-first order of the URDF tree with children sorted by joint name: the order
/// Pinocchio uses (LF_HAA, LF_HFE, LF_KFE, LH_*, RF_*, RH_* for ANYmal).
class RobotModel {
 public:
  /// Parse `urdf_path` and attach the four foot frames named in `feet` (link names, e.g. "LF_FOOT").
  /// \throws std::invalid_argument on a missing file, an unsupported joint type, or an unknown foot.
  RobotModel(const std::string& urdf_path, const std::vector<std::string>& feet,
             const std::string& srdf_path = "");

  /// Build from URDF text (no file needed); `name` is used in messages only.
  static RobotModel fromUrdfString(const std::string& urdf_xml, const std::vector<std::string>& feet,
                                   const std::string& name = "robot");

  /// Read the SRDF's `group_state` entries into reference configurations. \throws std::invalid_argument
  void loadSrdf(const std::string& srdf_path);

  int nq() const { return static_cast<int>(joints_.size()); }
  const std::string& name() const { return name_; }
  const std::vector<Joint>& joints() const { return joints_; }
  const std::vector<Frame>& feet() const { return feet_; }
  std::vector<std::string> jointNames() const;
  std::vector<std::string> footNames() const;
  int jointIndex(const std::string& name) const;  ///< \throws std::invalid_argument if unknown

  double baseMass() const { return base_mass_; }
  const Eigen::Vector3d& baseCom() const { return base_com_; }
  /// The base body's rotational inertia about the base frame's origin [kg m^2] (its welded links lumped in).
  const Eigen::Matrix3d& baseInertia() const { return base_inertia_; }
  double totalMass() const { return total_mass_; }

  Eigen::VectorXd lowerLimits() const;
  Eigen::VectorXd upperLimits() const;
  Eigen::VectorXd effortLimits() const;
  Eigen::VectorXd velocityLimits() const;
  /// Override position limits (URDF limits are sometimes placeholders, e.g. ANYmal B's +-9.42 rad).
  void setPositionLimits(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper);

  /// Joint indices of leg `leg` (hip to knee), ordered from the base outwards.
  const std::array<int, kJointsPerLeg>& legJoints(int leg) const { return leg_joints_.at(leg); }
  bool hasLegStructure() const { return has_leg_structure_; }

  const std::map<std::string, Eigen::VectorXd>& referenceConfigurations() const { return references_; }
  void addReferenceConfiguration(const std::string& name, const Eigen::VectorXd& q);
  /// \throws std::invalid_argument if `name` is unknown (the message lists the known ones).
  const Eigen::VectorXd& referenceConfiguration(const std::string& name) const;

 private:
  RobotModel() = default;
  /// Derive total mass and the leg structure once the parser has set joints, feet and inertias.
  void finalize();

  std::string name_;
  std::vector<Joint> joints_;
  std::vector<Frame> feet_;
  double base_mass_ = 0.0;
  Eigen::Vector3d base_com_ = Eigen::Vector3d::Zero();
  Eigen::Matrix3d base_inertia_ = Eigen::Matrix3d::Zero();
  double total_mass_ = 0.0;
  std::array<std::array<int, kJointsPerLeg>, kNumLegs> leg_joints_{};
  bool has_leg_structure_ = false;
  std::map<std::string, Eigen::VectorXd> references_;

  friend RobotModel parseUrdf(const std::string&, bool, const std::vector<std::string>&);
};

/// Parse URDF text (`is_path` false) or a URDF file into a model. Used by the constructors.
RobotModel parseUrdf(const std::string& source, bool is_path, const std::vector<std::string>& feet);

/// Read `group_state` joint values from an SRDF file: name -> (joint name -> value).
std::map<std::string, std::map<std::string, double>> readSrdfGroupStates(const std::string& srdf_path);

}  // namespace latentctl
