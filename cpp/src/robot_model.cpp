/// \file robot_model.cpp
/// RobotModel: construction, leg structure, limits and reference configurations.

#include "latentctl/robot_model.hpp"

#include <stdexcept>

namespace latentctl {

RobotModel::RobotModel(const std::string& urdf_path, const std::vector<std::string>& feet,
                       const std::string& srdf_path) {
  *this = parseUrdf(urdf_path, /*is_path=*/true, feet);
  if (!srdf_path.empty()) loadSrdf(srdf_path);
}

RobotModel RobotModel::fromUrdfString(const std::string& urdf_xml, const std::vector<std::string>& feet,
                                      const std::string& name) {
  RobotModel model = parseUrdf(urdf_xml, /*is_path=*/false, feet);
  if (model.name_.empty()) model.name_ = name;
  return model;
}

void RobotModel::finalize() {
  total_mass_ = base_mass_;
  for (const auto& j : joints_) total_mass_ += j.mass;

  // A leg is the chain of joints from a foot up to the base; the package's statics and IK need four legs
  // of three joints that together use every joint exactly once.
  has_leg_structure_ = true;
  std::vector<int> owner(joints_.size(), -1);
  for (int leg = 0; leg < kNumLegs; ++leg) {
    std::vector<int> chain;
    for (int j = feet_[leg].parent; j >= 0; j = joints_[j].parent) chain.insert(chain.begin(), j);
    if (chain.size() != static_cast<size_t>(kJointsPerLeg)) {
      has_leg_structure_ = false;
      continue;
    }
    for (int k = 0; k < kJointsPerLeg; ++k) {
      leg_joints_[leg][k] = chain[k];
      if (owner[chain[k]] >= 0) has_leg_structure_ = false;
      owner[chain[k]] = leg;
    }
  }
  for (int o : owner) has_leg_structure_ = has_leg_structure_ && o >= 0;
}

void RobotModel::loadSrdf(const std::string& srdf_path) {
  for (const auto& [state, values] : readSrdfGroupStates(srdf_path)) {
    // Joints the state does not mention stay at zero (Pinocchio's neutral configuration for revolute joints).
    Eigen::VectorXd q = Eigen::VectorXd::Zero(nq());
    for (const auto& [joint, value] : values) {
      for (int j = 0; j < nq(); ++j)
        if (joints_[j].name == joint) q[j] = value;
    }
    references_[state] = q;
  }
}

std::vector<std::string> RobotModel::jointNames() const {
  std::vector<std::string> names;
  for (const auto& j : joints_) names.push_back(j.name);
  return names;
}

std::vector<std::string> RobotModel::footNames() const {
  std::vector<std::string> names;
  for (const auto& f : feet_) names.push_back(f.name);
  return names;
}

int RobotModel::jointIndex(const std::string& name) const {
  for (int j = 0; j < nq(); ++j)
    if (joints_[j].name == name) return j;
  std::string known;
  for (const auto& j : joints_) known += (known.empty() ? "" : ", ") + j.name;
  throw std::invalid_argument("unknown joint '" + name + "'; joints are: " + known);
}

namespace {
template <class F>
Eigen::VectorXd collect(const std::vector<Joint>& joints, F field) {
  Eigen::VectorXd v(joints.size());
  for (size_t j = 0; j < joints.size(); ++j) v[j] = field(joints[j]);
  return v;
}
}  // namespace

Eigen::VectorXd RobotModel::lowerLimits() const { return collect(joints_, [](const Joint& j) { return j.lower; }); }
Eigen::VectorXd RobotModel::upperLimits() const { return collect(joints_, [](const Joint& j) { return j.upper; }); }
Eigen::VectorXd RobotModel::effortLimits() const { return collect(joints_, [](const Joint& j) { return j.effort; }); }
Eigen::VectorXd RobotModel::velocityLimits() const { return collect(joints_, [](const Joint& j) { return j.velocity; }); }

void RobotModel::setPositionLimits(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper) {
  if (lower.size() != nq() || upper.size() != nq())
    throw std::invalid_argument("position limits must have " + std::to_string(nq()) + " entries");
  for (int j = 0; j < nq(); ++j) {
    if (!(lower[j] <= upper[j]))
      throw std::invalid_argument("lower limit above upper limit (or NaN) for joint '" + joints_[j].name + "'");
    joints_[j].lower = lower[j];
    joints_[j].upper = upper[j];
  }
}

void RobotModel::addReferenceConfiguration(const std::string& name, const Eigen::VectorXd& q) {
  if (q.size() != nq()) throw std::invalid_argument("reference configuration must have " + std::to_string(nq()) + " entries");
  references_[name] = q;
}

const Eigen::VectorXd& RobotModel::referenceConfiguration(const std::string& name) const {
  const auto it = references_.find(name);
  if (it != references_.end()) return it->second;
  std::string known;
  for (const auto& [k, v] : references_) known += (known.empty() ? "" : ", ") + k;
  throw std::invalid_argument("unknown reference configuration '" + name + "'; known: " +
                              (known.empty() ? "none (load an SRDF)" : known));
}

}  // namespace latentctl
