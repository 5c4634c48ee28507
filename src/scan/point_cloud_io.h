#pragma once
// Point-cloud files: PLY (binary little-endian, doubles, written; ASCII and binary little-endian with float or
// double x, y, z read), XYZ (text, one "x y z" per line, '#' comments) and PCD (ASCII, written).

#include <string>
#include <vector>

#include "geometry/rigid_transform.h"

namespace scancell::scan {

using geometry::Vector3;

enum class CloudFormat { kPly, kXyz, kPcd };

// From the file name's extension (.ply, .xyz/.txt, .pcd); throws std::invalid_argument otherwise.
CloudFormat cloud_format_from_path(const std::string& path);

// Writes atomically enough for a tool (to the path directly); throws std::runtime_error on an I/O error.
void write_point_cloud(const std::string& path, const std::vector<Vector3>& points_mm);
void write_point_cloud(const std::string& path, const std::vector<Vector3>& points_mm, CloudFormat format);

// Reads PLY or XYZ (by extension). Throws std::runtime_error with the reason for a file it cannot read.
std::vector<Vector3> read_point_cloud(const std::string& path);

}  // namespace scancell::scan
