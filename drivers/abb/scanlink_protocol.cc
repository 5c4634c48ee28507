#include "drivers/abb/scanlink_protocol.h"

#include <bit>
#include <cmath>
#include <stdexcept>

namespace scancell::drivers::abb {
namespace {

static_assert(std::endian::native == std::endian::little, "scanlink encoding assumes a little-endian host");

void put_u32(std::vector<std::uint8_t>& out, std::uint32_t value) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(value >> (8 * i)));
}
std::uint32_t get_u32(const std::uint8_t* bytes) {
  return static_cast<std::uint32_t>(bytes[0]) | static_cast<std::uint32_t>(bytes[1]) << 8 |
         static_cast<std::uint32_t>(bytes[2]) << 16 | static_cast<std::uint32_t>(bytes[3]) << 24;
}

}  // namespace

std::string status_text(std::int32_t status_code) {
  switch (status_code) {
    case status::ok:
      return "ok";
    case status::bad_message:
      return "bad message";
    case status::unknown_type:
      return "unknown type or not served on this port";
    case status::busy:
      return "busy";
    case status::unreachable:
      return "unreachable (no inverse-kinematics solution or path)";
    case status::outside_limits:
      return "outside limits";
    case status::motors_off:
      return "motors off or not in automatic mode";
    case status::stopped:
      return "stopped on request";
    case status::controller_error:
      return "controller error";
  }
  return "status " + std::to_string(status_code);
}

std::vector<std::uint8_t> encode_frame(std::uint16_t type, std::uint32_t sequence, std::int32_t status_code,
                                       const std::vector<std::uint8_t>& payload) {
  if (kHeaderBytes + payload.size() > kMaxFrameBytes) {
    throw std::invalid_argument("scanlink frame of " + std::to_string(kHeaderBytes + payload.size()) +
                                " bytes is over the 1024-byte limit");
  }
  std::vector<std::uint8_t> frame;
  frame.reserve(kHeaderBytes + payload.size());
  put_u32(frame, static_cast<std::uint32_t>(kMinLength + payload.size()));
  frame.push_back(static_cast<std::uint8_t>(type));
  frame.push_back(static_cast<std::uint8_t>(type >> 8));
  frame.push_back(static_cast<std::uint8_t>(kProtocolVersion));
  frame.push_back(static_cast<std::uint8_t>(kProtocolVersion >> 8));
  put_u32(frame, sequence);
  put_u32(frame, static_cast<std::uint32_t>(status_code));
  frame.insert(frame.end(), payload.begin(), payload.end());
  return frame;
}

FrameHeader decode_header(const std::uint8_t* bytes) {
  FrameHeader header;
  header.length = get_u32(bytes);
  header.type = static_cast<std::uint16_t>(bytes[4] | bytes[5] << 8);
  header.version = static_cast<std::uint16_t>(bytes[6] | bytes[7] << 8);
  header.sequence = get_u32(bytes + 8);
  header.status = static_cast<std::int32_t>(get_u32(bytes + 12));
  return header;
}

PayloadWriter& PayloadWriter::f32(double value) { return u32(std::bit_cast<std::uint32_t>(static_cast<float>(value))); }
PayloadWriter& PayloadWriter::u32(std::uint32_t value) {
  put_u32(bytes_, value);
  return *this;
}
PayloadWriter& PayloadWriter::i32(std::int32_t value) { return u32(static_cast<std::uint32_t>(value)); }

PayloadWriter& PayloadWriter::text(const std::string& value) {
  bytes_.insert(bytes_.end(), value.begin(), value.end());
  return *this;
}

PayloadWriter& PayloadWriter::time(double seconds) {
  double whole = std::floor(seconds);
  double micro = std::round((seconds - whole) * 1e6);
  if (micro >= 1e6) {
    whole += 1.0;
    micro -= 1e6;
  }
  u32(static_cast<std::uint32_t>(whole));
  return u32(static_cast<std::uint32_t>(micro));
}

PayloadWriter& PayloadWriter::pose(const geometry::AbbPose& pose) {
  for (double value : {pose.x_mm, pose.y_mm, pose.z_mm, pose.q1, pose.q2, pose.q3, pose.q4}) f32(value);
  return *this;
}

PayloadWriter& PayloadWriter::joints(const std::array<double, 6>& joints_deg) {
  for (double value : joints_deg) f32(value);
  return *this;
}

double PayloadReader::f32() { return std::bit_cast<float>(u32()); }
std::uint32_t PayloadReader::u32() {
  if (remaining() < 4) throw std::out_of_range("scanlink payload too short");
  const std::uint32_t value = get_u32(data_ + offset_);
  offset_ += 4;
  return value;
}
std::int32_t PayloadReader::i32() { return static_cast<std::int32_t>(u32()); }

double PayloadReader::time() {
  const double seconds = u32();
  const double microseconds = u32();
  return seconds + microseconds * 1e-6;
}

geometry::AbbPose PayloadReader::pose() {
  geometry::AbbPose pose;
  pose.x_mm = f32();
  pose.y_mm = f32();
  pose.z_mm = f32();
  pose.q1 = f32();
  pose.q2 = f32();
  pose.q3 = f32();
  pose.q4 = f32();
  return pose;
}

std::array<double, 6> PayloadReader::joints() {
  std::array<double, 6> joints{};
  for (double& joint : joints) joint = f32();
  return joints;
}

}  // namespace scancell::drivers::abb
