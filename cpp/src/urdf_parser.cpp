/// \file urdf_parser.cpp
/// The only file that touches urdfdom: URDF text -> RobotModel (revolute tree, lumped inertias, feet).

#include <tinyxml.h>
#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <stdexcept>

#include "latentctl/robot_model.hpp"

namespace latentctl {
namespace {

Eigen::Isometry3d toIsometry(const urdf::Pose& pose) {
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  const Eigen::Quaterniond rot(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z);
  m.linear() = rot.normalized().toRotationMatrix();
  m.translation() << pose.position.x, pose.position.y, pose.position.z;
  return m;
}

/// Walks the URDF tree depth-first (children in urdfdom's order, sorted by joint name, as Pinocchio does),
/// creating one Joint per revolute joint and lumping fixed-joint children into their moving parent.
struct TreeBuilder {
  std::vector<Joint> joints;
  double base_mass = 0.0;
  Eigen::Vector3d base_mc = Eigen::Vector3d::Zero();     // mass-weighted CoM of the base [kg m]
  std::vector<Eigen::Vector3d> joint_mc;                 // per joint, in its own frame
  Eigen::Matrix3d base_inertia = Eigen::Matrix3d::Zero();  // about the base frame's origin [kg m^2]
  std::map<std::string, Frame> link_frames;              // every link: body and placement in it

  void addInertia(int body, const Eigen::Isometry3d& body_M_link, const urdf::Link& link) {
    if (!link.inertial) return;
    const double m = link.inertial->mass;
    if (!std::isfinite(m) || m < 0.0)
      throw std::invalid_argument("URDF: link '" + link.name + "' has mass " + std::to_string(m) +
                                  " (expected a finite, nonnegative number of kg)");
    if (m == 0.0) return;
    const Eigen::Isometry3d body_M_inertial = body_M_link * toIsometry(link.inertial->origin);
    const Eigen::Vector3d c = body_M_inertial.translation();
    // the link's inertia tensor (about its CoM, in its inertial frame) rotated into the body frame and moved
    // to the body frame's origin (parallel axes): what the body's spatial inertia needs
    const urdf::Inertial& in = *link.inertial;
    Eigen::Matrix3d I_c;
    I_c << in.ixx, in.ixy, in.ixz, in.ixy, in.iyy, in.iyz, in.ixz, in.iyz, in.izz;
    if (!I_c.allFinite())
      throw std::invalid_argument("URDF: link '" + link.name + "' has a non-finite inertia tensor");
    const Eigen::Matrix3d R = body_M_inertial.linear();
    const Eigen::Matrix3d I_o = R * I_c * R.transpose() + m * (c.squaredNorm() * Eigen::Matrix3d::Identity() - c * c.transpose());
    if (body < 0) {
      base_mass += m;
      base_mc += m * c;
      base_inertia += I_o;
    } else {
      joints[body].mass += m;
      joint_mc[body] += m * c;
      joints[body].inertia += I_o;
    }
  }

  /// Depth-first, children in order, with an explicit stack: a chain of thousands of fixed links cannot
  /// overflow the call stack. Each entry is a link reached through `via` (null for the root) from `body`,
  /// with body_M_origin the placement of that joint's origin in the body.
  struct Pending {
    const urdf::Link* link;
    const urdf::Joint* via;
    int body;
    Eigen::Isometry3d body_M_origin;
  };

  void build(const urdf::Link& root) {
    std::vector<Pending> stack{{&root, nullptr, -1, Eigen::Isometry3d::Identity()}};
    while (!stack.empty()) {
      const Pending item = stack.back();
      stack.pop_back();
      int body = item.body;
      Eigen::Isometry3d body_M_link = item.body_M_origin;
      if (item.via && item.via->type != urdf::Joint::FIXED) {
        const urdf::Joint& ujoint = *item.via;
        Joint j;
        j.name = ujoint.name;
        j.parent = body;
        j.placement = item.body_M_origin;
        j.axis = Eigen::Vector3d(ujoint.axis.x, ujoint.axis.y, ujoint.axis.z);
        if (j.axis.norm() < 1e-12) throw std::invalid_argument("URDF: joint '" + j.name + "' has a zero axis");
        j.axis.normalize();
        j.com.setZero();
        const double inf = std::numeric_limits<double>::infinity();
        const bool limited = ujoint.type == urdf::Joint::REVOLUTE && ujoint.limits;
        j.lower = limited ? ujoint.limits->lower : -inf;
        j.upper = limited ? ujoint.limits->upper : inf;
        j.effort = ujoint.limits ? ujoint.limits->effort : inf;
        j.velocity = ujoint.limits ? ujoint.limits->velocity : inf;
        joints.push_back(j);
        joint_mc.emplace_back(Eigen::Vector3d::Zero());
        body = static_cast<int>(joints.size()) - 1;
        body_M_link = Eigen::Isometry3d::Identity();
      }
      const urdf::Link& link = *item.link;
      link_frames[link.name] = Frame{link.name, body, body_M_link};
      addInertia(body, body_M_link, link);
      // pushed in reverse, so that the first child joint is visited first (the recursive order)
      for (auto it = link.child_joints.rbegin(); it != link.child_joints.rend(); ++it) {
        const urdf::Joint& ujoint = **it;
        const auto child = std::find_if(link.child_links.begin(), link.child_links.end(),
                                        [&](const auto& l) { return l->name == ujoint.child_link_name; });
        if (child == link.child_links.end()) throw std::invalid_argument("URDF: joint '" + ujoint.name + "' has no child link");
        if (ujoint.type != urdf::Joint::FIXED && ujoint.type != urdf::Joint::REVOLUTE &&
            ujoint.type != urdf::Joint::CONTINUOUS)
          throw std::invalid_argument("URDF: joint '" + ujoint.name +
                                      "' has an unsupported type (only revolute, continuous and fixed joints)");
        stack.push_back({child->get(), &ujoint, body,
                         body_M_link * toIsometry(ujoint.parent_to_joint_origin_transform)});
      }
    }
  }
};

}  // namespace

/// urdfdom drops an <inertial> whose mass does not parse (a typo, "nan", "1e400") with only a message on
/// stderr, and the link then weighs nothing: every mass must be a finite, nonnegative number.
void checkMasses(const std::string& xml) {
  TiXmlDocument doc;
  doc.Parse(xml.c_str());
  const TiXmlElement* robot = doc.FirstChildElement("robot");
  if (doc.Error() || !robot) return;  // urdfdom reports malformed XML itself
  for (const TiXmlElement* link = robot->FirstChildElement("link"); link; link = link->NextSiblingElement("link")) {
    const TiXmlElement* inertial = link->FirstChildElement("inertial");
    const TiXmlElement* mass = inertial ? inertial->FirstChildElement("mass") : nullptr;
    if (!mass) continue;
    const char* name = link->Attribute("name");
    const char* value = mass->Attribute("value");
    const std::string text = value ? value : "";
    char* end = nullptr;
    const double m = std::strtod(text.c_str(), &end);
    while (end && std::isspace(static_cast<unsigned char>(*end))) ++end;
    if (text.empty() || end == text.c_str() || *end != '\0' || !std::isfinite(m))  // negative: TreeBuilder
      throw std::invalid_argument("URDF: link '" + std::string(name ? name : "?") + "' has the mass '" + text +
                                  "', expected a finite number [kg] (urdfdom would drop it without a word)");
  }
}

RobotModel parseUrdf(const std::string& source, bool is_path, const std::vector<std::string>& feet) {
  std::string xml = source;
  if (is_path) {
    std::ifstream in(source);
    if (!in) throw std::invalid_argument("URDF file not found or unreadable: '" + source + "'");
    std::stringstream ss;
    ss << in.rdbuf();
    xml = ss.str();
  }
  checkMasses(xml);
  const urdf::ModelInterfaceSharedPtr urdf = urdf::parseURDF(xml);
  if (!urdf || !urdf->getRoot())
    throw std::invalid_argument("could not parse URDF" + (is_path ? " '" + source + "'" : std::string()));

  TreeBuilder tree;
  tree.build(*urdf->getRoot());
  if (tree.joints.empty()) throw std::invalid_argument("URDF '" + urdf->getName() + "' has no revolute joint");
  double mass = tree.base_mass;
  for (const auto& j : tree.joints) mass += j.mass;
  if (!(mass > 0.0))
    throw std::invalid_argument("URDF '" + urdf->getName() + "' has no mass: every link's <inertial> mass is zero "
                                "or missing (a centre of mass and gravity torques need one)");

  RobotModel model;
  model.name_ = urdf->getName();
  for (size_t j = 0; j < tree.joints.size(); ++j) {
    Joint& joint = tree.joints[j];
    joint.com = joint.mass > 0.0 ? Eigen::Vector3d(tree.joint_mc[j] / joint.mass) : Eigen::Vector3d::Zero();
  }
  model.joints_ = std::move(tree.joints);
  model.base_mass_ = tree.base_mass;
  model.base_com_ = tree.base_mass > 0.0 ? Eigen::Vector3d(tree.base_mc / tree.base_mass) : Eigen::Vector3d::Zero();
  model.base_inertia_ = tree.base_inertia;

  if (static_cast<int>(feet.size()) != kNumLegs)
    throw std::invalid_argument("expected " + std::to_string(kNumLegs) + " foot names, got " + std::to_string(feet.size()));
  std::set<std::string> seen;
  for (const auto& foot : feet) {
    const auto it = tree.link_frames.find(foot);
    if (it == tree.link_frames.end()) {
      std::string leaves;
      for (const auto& [name, frame] : tree.link_frames) {
        const auto link = urdf->getLink(name);
        if (link && link->child_links.empty()) leaves += (leaves.empty() ? "" : ", ") + name;
      }
      throw std::invalid_argument("unknown foot link '" + foot + "' in URDF '" + model.name_ +
                                  "'; leaf links are: " + leaves);
    }
    if (!seen.insert(foot).second) throw std::invalid_argument("foot link '" + foot + "' given twice");
    model.feet_.push_back(it->second);
  }
  model.finalize();
  return model;
}

}  // namespace latentctl
