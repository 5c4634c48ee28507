// Fuzzes the PLY reader (src/base/ply_file.h), which reads files from outside: scan clouds brought back for
// a merge or a reprocess, the simulator's meshes and ground-truth surfaces. Checks besides ASan/UBSan: a file
// is read or refused with a std::runtime_error (nothing else escapes), and what is read is no larger than the
// bytes can hold (a vertex takes at least 3 bytes in any encoding; a triangle comes from a list entry of at
// least one byte) and every vertex is finite and every triangle index is a vertex. libFuzzer's -timeout and
// -rss_limit_mb catch a file whose cost is not bounded by its size. fuzz/README.md: how to run it.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string_view>

#include "base/ply_file.h"

namespace {

void check(bool condition, const char* what) {
  if (!condition) {
    std::fprintf(stderr, "ply_file_fuzzer: invariant broken: %s\n", what);
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  scancell::base::PlyMesh mesh;
  try {
    mesh = scancell::base::read_ply_bytes(bytes, "input.ply");
  } catch (const std::runtime_error&) {
    return 0;  // refused, with its reason
  }
  check(mesh.vertices.size() <= size / 3, "more vertices than the bytes can hold");
  check(mesh.triangles.size() <= size, "more triangles than the bytes can hold");
  for (const auto& vertex : mesh.vertices) {
    check(std::isfinite(vertex[0]) && std::isfinite(vertex[1]) && std::isfinite(vertex[2]), "a vertex not finite");
  }
  for (const auto& triangle : mesh.triangles) {
    for (const std::uint32_t index : triangle) check(index < mesh.vertices.size(), "a face index past the vertices");
  }
  return 0;
}

#ifdef SCANCELL_PLY_REPLAY_MAIN
// The normal build's replay of the saved inputs (no libFuzzer).
#include "replay_inputs.h"

int main(int argc, char** argv) {
  const auto count = scancell::fuzz::replay_inputs(argc, argv);
  if (!count) return 2;
  std::printf("replayed %zu inputs through the PLY harness\n", *count);
  return *count > 0 ? 0 : 1;
}
#endif
