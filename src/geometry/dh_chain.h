#pragma once
// Forward kinematics of a serial arm in standard Denavit–Hartenberg form. The simulator's IRB 4400 model
// and its tests use it (abb-link.md gives the table).

#include <span>

#include "geometry/rigid_transform.h"

namespace scancell::geometry {

// Standard DH: link transform = Rz(θ + θ_offset) · Tz(d) · Tx(a) · Rx(α).
struct DhLink {
  double d_mm = 0.0;
  double a_mm = 0.0;
  double alpha_rad = 0.0;
  double theta_offset_rad = 0.0;
};

Isometry3 dh_link_transform(const DhLink& link, double joint_rad);

// base_from_flange for serial joint angles (one per link, radians). Throws std::invalid_argument when the
// counts differ.
Isometry3 forward_kinematics(std::span<const DhLink> links, std::span<const double> joints_rad);

}  // namespace scancell::geometry
