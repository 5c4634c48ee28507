#pragma once
// The scanlink codec (abb-link.md, version 1), the one encoding and decoding of the protocol: the client
// (abb_robot.cc, scanlink_connection.cc), the simulated controller (simulators/abb_link_server.cc) and the
// tests all use it. A frame is little-endian: a 16-byte header (u32 length of the bytes after it, u16 type,
// u16 version, u32 sequence, i32 status) and a payload, 1024 bytes at most in all. The status flags of
// STATUS and POSE_SAMPLE are drivers::RobotFlags::bits() (robot.h).

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "geometry/abb_pose.h"

namespace scancell::drivers::abb {

inline constexpr std::uint16_t kProtocolVersion = 1;
inline constexpr std::size_t kHeaderBytes = 16;
inline constexpr std::size_t kMaxFrameBytes = 1024;
inline constexpr std::uint32_t kMinLength = 12;                  // header after the length field
inline constexpr std::uint32_t kMaxLength = kMaxFrameBytes - 4;  // 1020

enum class MessageType : std::uint16_t {
  ping = 1,
  info = 2,
  get_pose = 3,
  move_l = 4,
  move_j = 5,
  stop = 6,
  status = 7,
  clock = 8,
  stream_start = 10,
  pose_sample = 11,
  stream_stop = 12,
  motion_done = 20,
};

// The header's type field of a message type.
constexpr std::uint16_t type_code(MessageType type) { return static_cast<std::uint16_t>(type); }

// Status codes of abb-link.md.
namespace status {
inline constexpr std::int32_t ok = 0;
inline constexpr std::int32_t bad_message = -1;
inline constexpr std::int32_t unknown_type = -2;
inline constexpr std::int32_t busy = -3;
inline constexpr std::int32_t unreachable = -4;
inline constexpr std::int32_t outside_limits = -5;
inline constexpr std::int32_t motors_off = -6;
inline constexpr std::int32_t stopped = -7;
inline constexpr std::int32_t controller_error = -8;
}  // namespace status

// "bad message", "busy", … for a status code; "status N" for an unknown one.
std::string status_text(std::int32_t status_code);

struct FrameHeader {
  std::uint32_t length = kMinLength;
  std::uint16_t type = 0;
  std::uint16_t version = kProtocolVersion;
  std::uint32_t sequence = 0;
  std::int32_t status = 0;
};

struct Frame {
  FrameHeader header;
  std::vector<std::uint8_t> payload;
};

// The whole frame, length field set from the payload. Throws std::invalid_argument over 1024 bytes.
std::vector<std::uint8_t> encode_frame(std::uint16_t type, std::uint32_t sequence, std::int32_t status,
                                       const std::vector<std::uint8_t>& payload = {});
inline std::vector<std::uint8_t> encode_frame(MessageType type, std::uint32_t sequence, std::int32_t status,
                                              const std::vector<std::uint8_t>& payload = {}) {
  return encode_frame(type_code(type), sequence, status, payload);
}
FrameHeader decode_header(const std::uint8_t* bytes);  // kHeaderBytes bytes
// Whether a header's length field is one a frame may have (12..1020); a stream with another cannot be
// resynchronised.
constexpr bool length_allowed(std::uint32_t length) { return length >= kMinLength && length <= kMaxLength; }

// Little-endian payload writer (as RAPID's PackRawBytes writes it).
class PayloadWriter {
 public:
  PayloadWriter& f32(double value);
  PayloadWriter& u32(std::uint32_t value);
  PayloadWriter& i32(std::int32_t value);
  // The bytes of a string, no length or terminator (INFO's text).
  PayloadWriter& text(const std::string& value);
  // Controller time: u32 seconds + u32 microseconds.
  PayloadWriter& time(double seconds);
  // x y z (mm) then q1..q4 (w first), f32 each.
  PayloadWriter& pose(const geometry::AbbPose& pose);
  PayloadWriter& joints(const std::array<double, 6>& joints_deg);
  const std::vector<std::uint8_t>& bytes() const { return bytes_; }

 private:
  std::vector<std::uint8_t> bytes_;
};

// Reads a payload field by field; each read throws std::out_of_range past the end.
class PayloadReader {
 public:
  explicit PayloadReader(const std::vector<std::uint8_t>& bytes) : data_(bytes.data()), size_(bytes.size()) {}
  PayloadReader(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  double f32();
  std::uint32_t u32();
  std::int32_t i32();
  double time();
  geometry::AbbPose pose();
  std::array<double, 6> joints();
  std::size_t remaining() const { return size_ - offset_; }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t offset_ = 0;
};

// Payload sizes of abb-link.md.
inline constexpr std::size_t kTimeBytes = 8;
inline constexpr std::size_t kPoseBytes = 28;
inline constexpr std::size_t kJointsBytes = 24;
inline constexpr std::size_t kGetPoseReplyBytes = kTimeBytes + kPoseBytes + kJointsBytes;  // 60
inline constexpr std::size_t kPoseSampleBytes = kGetPoseReplyBytes + 4;                    // 64
inline constexpr std::size_t kMotionDoneBytes = kTimeBytes + kPoseBytes;                   // 36
inline constexpr std::size_t kMoveLRequestBytes = kPoseBytes + 4;                          // 32
inline constexpr std::size_t kMoveJRequestBytes = kJointsBytes + 4;                        // 28
inline constexpr std::size_t kStreamStartRequestBytes = 4;
inline constexpr std::size_t kStatusReplyBytes = 8;
inline constexpr std::size_t kMaxInfoTextBytes = 256;

}  // namespace scancell::drivers::abb
