#pragma once
// Frames of the ABB controller link "scanlink" version 1 (abb-link.md): 16-byte little-endian header
// (u32 length = 12 + payload, u16 type, u16 version, u32 sequence, i32 status) and a payload of f32/u32/i32,
// at most 1024 bytes in all. Used by the simulated controller and by its tests' client.

#include <array>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "geometry/abb_pose.h"

namespace scancell::simulators::abb_link {

inline constexpr std::uint16_t kVersion = 1;
inline constexpr std::size_t kHeaderBytes = 16;
inline constexpr std::size_t kMaxFrameBytes = 1024;
inline constexpr std::uint32_t kMinLength = 12;
inline constexpr std::uint32_t kMaxLength = kMaxFrameBytes - 4;

enum MessageType : std::uint16_t {
  kPing = 1,
  kInfo = 2,
  kGetPose = 3,
  kMoveL = 4,
  kMoveJ = 5,
  kStop = 6,
  kStatus = 7,
  kClock = 8,
  kStreamStart = 10,
  kPoseSample = 11,
  kStreamStop = 12,
  kMotionDone = 20,
};

struct Header {
  std::uint32_t length = kMinLength;
  std::uint16_t type = 0;
  std::uint16_t version = kVersion;
  std::uint32_t sequence = 0;
  std::int32_t status = 0;
};

Header decode_header(const std::uint8_t* bytes);

// Builds a payload field by field (little-endian, as RAPID's PackRawBytes writes it).
class PayloadWriter {
 public:
  void u32(std::uint32_t value);
  void i32(std::int32_t value);
  void f32(double value);
  void bytes(const std::string& text);
  // Controller time: u32 seconds + u32 microseconds.
  void time(double seconds);
  // x y z (mm) then q1..q4 (w first).
  void pose(const geometry::AbbPose& pose);
  void joints(const std::array<double, 6>& joints_deg);
  const std::vector<std::uint8_t>& data() const { return data_; }

 private:
  std::vector<std::uint8_t> data_;
};

// Reads a payload field by field; the caller has checked its size.
class PayloadReader {
 public:
  PayloadReader(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  std::uint32_t u32();
  std::int32_t i32();
  float f32();
  double time();
  geometry::AbbPose pose();
  std::array<double, 6> joints();
  std::size_t remaining() const { return size_ - offset_; }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t offset_ = 0;
};

// A whole frame: header with length = 12 + payload size.
std::vector<std::uint8_t> encode_frame(std::uint16_t type, std::uint32_t sequence, std::int32_t status,
                                       const std::vector<std::uint8_t>& payload = {});

}  // namespace scancell::simulators::abb_link
