#include "simulators/corrupt_reply.h"

#include <array>
#include <stdexcept>
#include <string>
#include <utility>

namespace scancell::simulators {
namespace {

constexpr std::array<std::pair<CorruptReply, const char*>, 5> kNames{{
    {CorruptReply::transaction_id, "transaction_id"},
    {CorruptReply::function_code, "function_code"},
    {CorruptReply::byte_count, "byte_count"},
    {CorruptReply::truncated_then_close, "truncated_then_close"},
    {CorruptReply::mbap_length, "mbap_length"},
}};

}  // namespace

CorruptReply corrupt_reply_from_name(const std::string& name) {
  for (const auto& [kind, text] : kNames) {
    if (name == text) return kind;
  }
  throw std::invalid_argument(std::string("'form' must be one of ") + corrupt_reply_names() + " (got '" + name + "')");
}

const char* corrupt_reply_name(CorruptReply kind) {
  for (const auto& [each, text] : kNames) {
    if (each == kind) return text;
  }
  return "unknown";
}

const char* corrupt_reply_names() {
  return "transaction_id, function_code, byte_count, truncated_then_close, mbap_length";
}

int corrupt_reply_count(double count) {
  if (!(count >= 0.0 && count <= 1e6) || count != static_cast<double>(static_cast<int>(count))) {
    throw std::invalid_argument("'count' must be a whole number of replies in 0..1000000 (got " +
                                std::to_string(count) + ")");
  }
  return static_cast<int>(count);
}

}  // namespace scancell::simulators
