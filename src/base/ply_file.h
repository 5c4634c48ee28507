#pragma once
// PLY files, read and written in one place: scan clouds (scan/point_cloud_io, scan/streaming_ply_writer),
// the simulator's meshes and its ground-truth surfaces (simulators/triangle_mesh, simulators/world).
// Hand-written: Debian 12 packages no PLY library (tinyply and happly are not packaged; VTK and PCL are far
// heavier than a header and two arrays).
//
// Read: ascii, binary_little_endian and binary_big_endian; every scalar type; vertex x, y, z of any scalar
// type (other vertex properties skipped); faces as a list of vertex indices (polygons become triangle fans);
// other elements skipped. Bounded before anything is allocated: a count the file's size cannot hold is
// refused, so a 60-byte file that claims 10^12 vertices costs nothing.
// Written: binary little-endian (float32 or float64) or ascii, vertices and optional triangles.

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace scancell::base {

struct PlyMesh {
  std::vector<std::array<double, 3>> vertices;
  std::vector<std::array<std::uint32_t, 3>> triangles;  // empty for a point cloud
};

// Throws std::runtime_error naming `path` and the reason ("…: truncated at vertex 12"). Refused besides: a
// header line over 4 KiB, an element of records with no property, a vertex that is not finite.
PlyMesh read_ply(const std::string& path);
// The same from bytes in memory (the fuzzer's entry, fuzz/ply_file_fuzzer.cc); `name` prefixes the errors.
PlyMesh read_ply_bytes(std::string_view bytes, const std::string& name);

enum class PlyEncoding { ascii, binary_float32, binary_float64 };

// The header for `vertex_count` vertices x, y, z (and `face_count` triangles as "list uchar int
// vertex_indices" when non-zero). `count_width` > 0 writes the vertex count zero-padded to that many digits
// (so it can be rewritten in place: StreamingPlyWriter); `count_offset` then receives where it starts.
std::string ply_header(PlyEncoding encoding, std::uint64_t vertex_count, std::uint64_t face_count,
                       const std::string& comment, int count_width = 0, std::size_t* count_offset = nullptr);

// Writes the whole file; throws std::runtime_error naming `path` on an I/O error.
void write_ply(const std::string& path, const PlyMesh& mesh, PlyEncoding encoding, const std::string& comment);

}  // namespace scancell::base
