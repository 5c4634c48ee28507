#include "simulators/abb_link_protocol.h"

#include <bit>
#include <cmath>
#include <stdexcept>

namespace scancell::simulators::abb_link {

namespace {

template <typename T>
T read_little_endian(const std::uint8_t* bytes) {
  // The wire is little-endian; so is every machine this runs on (x86-64, arm64): a memcpy suffices.
  static_assert(std::endian::native == std::endian::little, "scanlink frames are little-endian");
  T value;
  std::memcpy(&value, bytes, sizeof value);
  return value;
}

template <typename T>
void append_little_endian(std::vector<std::uint8_t>& data, T value) {
  // resize + memcpy rather than insert: GCC 12 warns falsely (-Wstringop-overflow) on the insert.
  const std::size_t at = data.size();
  data.resize(at + sizeof value);
  std::memcpy(data.data() + at, &value, sizeof value);
}

}  // namespace

Header decode_header(const std::uint8_t* bytes) {
  Header header;
  header.length = read_little_endian<std::uint32_t>(bytes);
  header.type = read_little_endian<std::uint16_t>(bytes + 4);
  header.version = read_little_endian<std::uint16_t>(bytes + 6);
  header.sequence = read_little_endian<std::uint32_t>(bytes + 8);
  header.status = read_little_endian<std::int32_t>(bytes + 12);
  return header;
}

void PayloadWriter::u32(std::uint32_t value) { append_little_endian(data_, value); }
void PayloadWriter::i32(std::int32_t value) { append_little_endian(data_, value); }
void PayloadWriter::f32(double value) { append_little_endian(data_, static_cast<float>(value)); }
void PayloadWriter::bytes(const std::string& text) {
  const std::size_t at = data_.size();
  data_.resize(at + text.size());
  std::memcpy(data_.data() + at, text.data(), text.size());
}

void PayloadWriter::time(double seconds) {
  double whole = std::floor(seconds);
  double micro = std::round((seconds - whole) * 1e6);
  if (micro >= 1e6) {
    whole += 1.0;
    micro -= 1e6;
  }
  u32(static_cast<std::uint32_t>(whole));
  u32(static_cast<std::uint32_t>(micro));
}

void PayloadWriter::pose(const geometry::AbbPose& pose) {
  for (double value : {pose.x_mm, pose.y_mm, pose.z_mm, pose.q1, pose.q2, pose.q3, pose.q4}) f32(value);
}

void PayloadWriter::joints(const std::array<double, 6>& joints_deg) {
  for (double value : joints_deg) f32(value);
}

std::uint32_t PayloadReader::u32() {
  if (remaining() < 4) throw std::out_of_range("scanlink payload too short");
  const auto value = read_little_endian<std::uint32_t>(data_ + offset_);
  offset_ += 4;
  return value;
}

std::int32_t PayloadReader::i32() { return static_cast<std::int32_t>(u32()); }

float PayloadReader::f32() {
  const std::uint32_t bits = u32();
  float value;
  std::memcpy(&value, &bits, sizeof value);
  return value;
}

double PayloadReader::time() {
  const std::uint32_t seconds = u32();
  const std::uint32_t micro = u32();
  return seconds + micro * 1e-6;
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

std::vector<std::uint8_t> encode_frame(std::uint16_t type, std::uint32_t sequence, std::int32_t status,
                                       const std::vector<std::uint8_t>& payload) {
  std::vector<std::uint8_t> frame;
  frame.reserve(kHeaderBytes + payload.size());
  append_little_endian(frame, static_cast<std::uint32_t>(kMinLength + payload.size()));
  append_little_endian(frame, type);
  append_little_endian(frame, kVersion);
  append_little_endian(frame, sequence);
  append_little_endian(frame, status);
  if (!payload.empty()) {
    const std::size_t at = frame.size();
    frame.resize(at + payload.size());
    std::memcpy(frame.data() + at, payload.data(), payload.size());
  }
  return frame;
}

}  // namespace scancell::simulators::abb_link
