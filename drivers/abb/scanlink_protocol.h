#pragma once
// The scanlink frame (abb-link.md, version 1): little-endian, a 16-byte header (u32 length of the bytes
// after it, u16 type, u16 version, u32 sequence, i32 status) and a payload, 1024 bytes at most in all.
// Pure encoding and decoding, shared by the client (abb_robot.cc) and whoever serves the protocol.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace scancell::drivers::abb {

inline constexpr std::uint16_t kProtocolVersion = 1;
inline constexpr std::size_t kHeaderBytes = 16;
inline constexpr std::size_t kMaxFrameBytes = 1024;
inline constexpr std::uint32_t kMinLength = 12;                       // header after the length field
inline constexpr std::uint32_t kMaxLength = kMaxFrameBytes - 4;       // 1020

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
                                       const std::vector<std::uint8_t>& payload);
FrameHeader decode_header(const std::uint8_t* bytes);  // kHeaderBytes bytes

// Little-endian payload writer and reader (f32, u32, i32).
class PayloadWriter {
 public:
  PayloadWriter& f32(double value);
  PayloadWriter& u32(std::uint32_t value);
  PayloadWriter& i32(std::int32_t value);
  const std::vector<std::uint8_t>& bytes() const { return bytes_; }

 private:
  std::vector<std::uint8_t> bytes_;
};

class PayloadReader {
 public:
  explicit PayloadReader(const std::vector<std::uint8_t>& bytes) : bytes_(bytes) {}
  // Each throws std::out_of_range past the end.
  double f32();
  std::uint32_t u32();
  std::int32_t i32();
  std::size_t remaining() const { return bytes_.size() - offset_; }

 private:
  const std::vector<std::uint8_t>& bytes_;
  std::size_t offset_ = 0;
};

// Payload sizes of abb-link.md.
inline constexpr std::size_t kTimeBytes = 8;
inline constexpr std::size_t kPoseBytes = 28;
inline constexpr std::size_t kJointsBytes = 24;
inline constexpr std::size_t kGetPoseReplyBytes = kTimeBytes + kPoseBytes + kJointsBytes;  // 60
inline constexpr std::size_t kPoseSampleBytes = kGetPoseReplyBytes + 4;                     // 64
inline constexpr std::size_t kMotionDoneBytes = kTimeBytes + kPoseBytes;                     // 36
inline constexpr std::size_t kMoveLRequestBytes = kPoseBytes + 4;                            // 32
inline constexpr std::size_t kMoveJRequestBytes = kJointsBytes + 4;                          // 28

}  // namespace scancell::drivers::abb
