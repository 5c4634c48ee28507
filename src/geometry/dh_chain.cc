#include "geometry/dh_chain.h"

#include <stdexcept>

namespace scancell::geometry {

Isometry3 dh_link_transform(const DhLink& link, double joint_rad) {
  Isometry3 transform = Isometry3::Identity();
  transform.rotate(Eigen::AngleAxisd(joint_rad + link.theta_offset_rad, Vector3::UnitZ()));
  transform.translate(Vector3(link.a_mm, 0.0, link.d_mm));
  transform.rotate(Eigen::AngleAxisd(link.alpha_rad, Vector3::UnitX()));
  return transform;
}

Isometry3 forward_kinematics(std::span<const DhLink> links, std::span<const double> joints_rad) {
  if (links.size() != joints_rad.size()) {
    throw std::invalid_argument("forward_kinematics: " + std::to_string(joints_rad.size()) + " joints for " +
                                std::to_string(links.size()) + " links");
  }
  Isometry3 base_from_link = Isometry3::Identity();
  for (std::size_t i = 0; i < links.size(); ++i)
    base_from_link = base_from_link * dh_link_transform(links[i], joints_rad[i]);
  return base_from_link;
}

}  // namespace scancell::geometry
