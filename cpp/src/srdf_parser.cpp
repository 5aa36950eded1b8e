/// \file srdf_parser.cpp
/// The only file that reads SRDF (tinyxml): named reference configurations (`group_state`).

#include <tinyxml.h>

#include <sstream>
#include <stdexcept>

#include "latentctl/robot_model.hpp"

namespace latentctl {

std::map<std::string, std::map<std::string, double>> readSrdfGroupStates(const std::string& srdf_path) {
  TiXmlDocument doc(srdf_path);
  if (!doc.LoadFile()) throw std::invalid_argument("SRDF file not found or not valid XML: '" + srdf_path + "'");
  const TiXmlElement* robot = doc.FirstChildElement("robot");
  if (!robot) throw std::invalid_argument("SRDF '" + srdf_path + "' has no <robot> element");
  std::map<std::string, std::map<std::string, double>> states;
  for (const TiXmlElement* gs = robot->FirstChildElement("group_state"); gs; gs = gs->NextSiblingElement("group_state")) {
    const char* name = gs->Attribute("name");
    if (!name) continue;
    auto& values = states[name];
    for (const TiXmlElement* j = gs->FirstChildElement("joint"); j; j = j->NextSiblingElement("joint")) {
      const char* jname = j->Attribute("name");
      const char* jvalue = j->Attribute("value");
      if (!jname || !jvalue) continue;
      std::istringstream in(jvalue);
      double v = 0.0;
      int count = 0;
      for (double x; in >> x; ++count) v = x;
      if (count == 1) values[jname] = v;  // multi-valued entries (the floating root joint) are not leg joints
    }
  }
  return states;
}

}  // namespace latentctl
