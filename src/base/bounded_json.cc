#include "base/bounded_json.h"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include <nlohmann/json.hpp>

namespace scancell::base {
namespace {

using Json = nlohmann::json;

// Where the parser is, kept from the callback's events: one frame per open object or array.
class PathTracker {
 public:
  // Called for every event; throws when a container would open past max_depth.
  void on_event(int depth, Json::parse_event_t event, const Json& parsed, int max_depth) {
    switch (event) {
      case Json::parse_event_t::object_start:
      case Json::parse_event_t::array_start:
        // nlohmann passes the number of containers already open: the new one is at depth + 1.
        if (depth + 1 > max_depth) {
          too_deep_ = true;
          throw std::length_error("nested deeper than " + std::to_string(max_depth) + " levels");
        }
        frames_.push_back(Frame{event == Json::parse_event_t::array_start, 0, {}});
        break;
      case Json::parse_event_t::key:
        if (!frames_.empty()) frames_.back().key = parsed.is_string() ? parsed.get<std::string>() : std::string();
        break;
      case Json::parse_event_t::object_end:
      case Json::parse_event_t::array_end:
        if (!frames_.empty()) frames_.pop_back();
        finished_value();
        break;
      case Json::parse_event_t::value:
        finished_value();
        break;
    }
  }

  bool too_deep() const { return too_deep_; }

  // `observations[3].points[12]`: the element being parsed when parsing stopped.
  std::string path() const {
    std::string out;
    for (const Frame& frame : frames_) {
      if (frame.is_array) {
        out += "[" + std::to_string(frame.index) + "]";
      } else if (!frame.key.empty()) {
        out += (out.empty() ? "" : ".") + frame.key;
      }
    }
    return out.empty() ? "the top level" : out;
  }

 private:
  struct Frame {
    bool is_array;
    std::size_t index;  // arrays: the element being parsed
    std::string key;    // objects: the key being parsed
  };
  void finished_value() {
    if (!frames_.empty() && frames_.back().is_array) ++frames_.back().index;
  }

  std::vector<Frame> frames_;
  bool too_deep_ = false;
};

std::string byte_text(std::size_t byte) { return "byte " + std::to_string(byte); }

// nlohmann's message without its "[json.exception.parse_error.101] parse error at line 1, column 5: " prefix.
std::string without_id(const Json::exception& error) {
  std::string message = error.what();
  if (const auto end = message.find("] "); end != std::string::npos) message.erase(0, end + 2);
  if (const auto colon = message.find(": "); message.rfind("parse error", 0) == 0 && colon != std::string::npos) {
    message.erase(0, colon + 2);
  }
  return message;
}

}  // namespace

std::string JsonLimits::Check() const {
  if (max_bytes == 0) return "max_bytes must be at least 1";
  if (max_depth < 1) return "max_depth must be at least 1";
  return {};
}

Json parse_json(std::string_view text, const JsonLimits& limits, const std::string& what) {
  if (text.size() > limits.max_bytes) {
    throw JsonInputError(JsonInputError::Kind::too_large, what + ": " + std::to_string(text.size()) +
                                                              " bytes is more than the maximum of " +
                                                              std::to_string(limits.max_bytes) + " bytes");
  }
  PathTracker tracker;
  // The callback keeps every value (returns true): it only watches the depth and the path. Its frames and
  // the parser's own stack are bounded by max_depth.
  const Json::parser_callback_t callback = [&tracker, &limits](int depth, Json::parse_event_t event, Json& parsed) {
    tracker.on_event(depth, event, parsed, limits.max_depth);
    return true;
  };
  try {
    return Json::parse(text.begin(), text.end(), callback, /*allow_exceptions=*/true, /*ignore_comments=*/false);
  } catch (const std::length_error& error) {
    if (!tracker.too_deep()) throw;
    throw JsonInputError(JsonInputError::Kind::too_deep, what + ": at " + tracker.path() + ": " + error.what());
  } catch (const Json::parse_error& error) {
    throw JsonInputError(JsonInputError::Kind::syntax, what + ": not valid JSON at " + tracker.path() + " (" +
                                                           byte_text(error.byte) + "): " + without_id(error));
  } catch (const Json::out_of_range& error) {
    // 406: a number too large for a double ("number overflow parsing '1e400'").
    throw JsonInputError(JsonInputError::Kind::syntax, what + ": at " + tracker.path() + ": " + without_id(error));
  }
}

Json read_json_file(const std::string& path, const JsonLimits& limits) {
  std::error_code error;
  const auto size = std::filesystem::file_size(path, error);
  if (error) throw std::runtime_error(path + ": cannot read: " + error.message());
  if (size > limits.max_bytes) {
    throw JsonInputError(JsonInputError::Kind::too_large, path + ": " + std::to_string(size) +
                                                              " bytes is more than the maximum of " +
                                                              std::to_string(limits.max_bytes) + " bytes");
  }
  std::ifstream file(path, std::ios::binary);
  if (!file) throw std::runtime_error(path + ": cannot open");
  std::string text(static_cast<std::size_t>(size), '\0');
  file.read(text.data(), static_cast<std::streamsize>(text.size()));
  if (!file) throw std::runtime_error(path + ": read failed");
  return parse_json(text, limits, path);
}

}  // namespace scancell::base
