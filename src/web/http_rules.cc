#include "web/http_rules.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <limits>

namespace scancell::web {
namespace {

std::string lower(std::string_view text) {
  std::string out(text);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::string_view trim(std::string_view text) {
  while (!text.empty() && (text.front() == ' ' || text.front() == '\t')) text.remove_prefix(1);
  while (!text.empty() && (text.back() == ' ' || text.back() == '\t')) text.remove_suffix(1);
  return text;
}

// A decimal number of at most 19 digits (no sign, no spaces); nullopt otherwise.
std::optional<std::uint64_t> parse_decimal(std::string_view text) {
  if (text.empty() || text.size() > 19) return std::nullopt;
  std::uint64_t value = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (error != std::errc() || end != text.data() + text.size()) return std::nullopt;
  return value;
}

// "name:port" → true when the name is one of the rules' and the port is theirs.
bool authority_allowed(std::string_view authority, const HostRules& rules) {
  const auto colon = authority.rfind(':');
  if (colon == std::string_view::npos || colon == 0) return false;
  const std::string_view name = authority.substr(0, colon);
  // "[::1]:7451": the colon found must be after the bracket, not inside the IPv6 literal.
  if (name.front() == '[' && name.back() != ']') return false;
  const auto port = parse_decimal(authority.substr(colon + 1));
  if (!port || *port != rules.port) return false;
  const std::string wanted = lower(name);
  return std::find(rules.names.begin(), rules.names.end(), wanted) != rules.names.end();
}

bool is_safe_path_byte(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-' || c == '/';
}

// "a/b.js" with every segment non-empty, not starting with '.', of safe bytes only.
bool is_safe_relative_path(std::string_view path) {
  if (path.empty() || path.size() > 512) return false;
  std::size_t start = 0;
  while (start <= path.size()) {
    const auto slash = path.find('/', start);
    const std::string_view segment = path.substr(start, slash == std::string_view::npos ? path.npos : slash - start);
    if (segment.empty() || segment.front() == '.') return false;
    for (char c : segment) {
      if (!is_safe_path_byte(c) || c == '/') return false;
    }
    if (slash == std::string_view::npos) break;
    start = slash + 1;
  }
  return true;
}

std::optional<std::int64_t> parse_id(std::string_view text) {
  if (text.empty() || text.size() > 18 || text.front() == '0') return std::nullopt;
  const auto value = parse_decimal(text);
  if (!value) return std::nullopt;
  return static_cast<std::int64_t>(*value);
}

}  // namespace

HostRules make_host_rules(const std::string& listen_host, const std::vector<std::string>& extra_names,
                          std::uint16_t port) {
  HostRules rules;
  rules.port = port;
  auto add = [&rules](std::string name) {
    name = lower(name);
    // An IPv6 literal appears in brackets in Host and Origin.
    if (name.find(':') != std::string::npos && name.front() != '[') name = "[" + name + "]";
    if (!name.empty() && std::find(rules.names.begin(), rules.names.end(), name) == rules.names.end()) {
      rules.names.push_back(std::move(name));
    }
  };
  add("localhost");
  add("127.0.0.1");
  add("::1");
  // A wildcard address is no name a client uses; such a server needs web.allowed_hosts for its LAN names.
  if (listen_host != "0.0.0.0" && listen_host != "::" && listen_host != "[::]") add(listen_host);
  for (const auto& name : extra_names) add(name);
  return rules;
}

bool host_allowed(std::string_view host_header, const HostRules& rules) {
  return authority_allowed(trim(host_header), rules);
}

bool origin_allowed(std::optional<std::string_view> origin_header, const HostRules& rules) {
  if (!origin_header) return true;
  std::string_view origin = trim(*origin_header);
  constexpr std::string_view kScheme = "http://";
  if (origin.size() <= kScheme.size() || lower(origin.substr(0, kScheme.size())) != kScheme) return false;
  origin.remove_prefix(kScheme.size());
  if (origin.find('/') != std::string_view::npos) return false;
  return authority_allowed(origin, rules);
}

ByteRange parse_range(std::string_view range_header, std::uint64_t file_bytes) {
  ByteRange whole;
  std::string_view text = trim(range_header);
  constexpr std::string_view kUnit = "bytes=";
  if (text.size() <= kUnit.size() || lower(text.substr(0, kUnit.size())) != kUnit) return whole;
  text.remove_prefix(kUnit.size());
  if (text.find(',') != std::string_view::npos) return whole;  // several ranges: the whole file
  text = trim(text);
  const auto dash = text.find('-');
  if (dash == std::string_view::npos) return whole;
  const std::string_view first_text = trim(text.substr(0, dash));
  const std::string_view last_text = trim(text.substr(dash + 1));
  ByteRange range;
  range.kind = ByteRange::Kind::partial;
  if (first_text.empty()) {
    // "bytes=-N": the last N bytes.
    const auto suffix = parse_decimal(last_text);
    if (!suffix) return whole;
    if (*suffix == 0 || file_bytes == 0) return ByteRange{ByteRange::Kind::unsatisfiable};
    range.first = file_bytes - std::min(*suffix, file_bytes);
    range.last = file_bytes - 1;
    return range;
  }
  const auto first = parse_decimal(first_text);
  if (!first) return whole;
  std::uint64_t last = std::numeric_limits<std::uint64_t>::max();
  if (!last_text.empty()) {
    const auto parsed = parse_decimal(last_text);
    if (!parsed || *parsed < *first) return whole;  // invalid ranges are ignored (RFC 9110 §14.2)
    last = *parsed;
  }
  if (*first >= file_bytes) return ByteRange{ByteRange::Kind::unsatisfiable};
  range.first = *first;
  range.last = std::min(last, file_bytes - 1);
  return range;
}

Route parse_route(std::string_view target) {
  Route route;
  if (const auto query = target.find_first_of("?#"); query != std::string_view::npos) target = target.substr(0, query);
  if (target.empty() || target.front() != '/') return route;
  target.remove_prefix(1);
  if (target.empty()) {
    route.kind = Route::Kind::console_file;
    route.file = "index.html";
    return route;
  }
  if (!is_safe_relative_path(target)) return route;
  if (target == "api") {
    route.kind = Route::Kind::websocket;
    return route;
  }
  constexpr std::string_view kClouds = "clouds/";
  constexpr std::string_view kJobs = "jobs/";
  constexpr std::string_view kThree = "three/";
  if (target.substr(0, kClouds.size()) == kClouds) {
    std::string_view name = target.substr(kClouds.size());
    const auto dot = name.find('.');
    const auto id = parse_id(name.substr(0, dot));
    if (!id) return route;
    if (dot != std::string_view::npos) {
      route.extension = std::string(name.substr(dot + 1));
      if (route.extension.empty() || route.extension.find('.') != std::string::npos) return route;
    }
    route.kind = Route::Kind::cloud;
    route.id = *id;
    return route;
  }
  if (target.substr(0, kJobs.size()) == kJobs) {
    // jobs/N/pictures/NAME.png
    std::string_view rest = target.substr(kJobs.size());
    const auto slash = rest.find('/');
    if (slash == std::string_view::npos) return route;
    const auto id = parse_id(rest.substr(0, slash));
    rest = rest.substr(slash + 1);
    constexpr std::string_view kPictures = "pictures/";
    constexpr std::string_view kPng = ".png";
    if (!id || rest.substr(0, kPictures.size()) != kPictures) return route;
    rest = rest.substr(kPictures.size());
    if (rest.size() <= kPng.size() || rest.substr(rest.size() - kPng.size()) != kPng) return route;
    const std::string_view name = rest.substr(0, rest.size() - kPng.size());
    if (name.find_first_of("./") != std::string_view::npos) return route;
    route.kind = Route::Kind::picture;
    route.id = *id;
    route.picture_name = std::string(name);
    return route;
  }
  if (target.substr(0, kThree.size()) == kThree) {
    route.kind = Route::Kind::three_js_file;
    route.file = std::string(target.substr(kThree.size()));
    return route;
  }
  route.kind = Route::Kind::console_file;
  route.file = std::string(target);
  return route;
}

std::string content_type_for(std::string_view file_name) {
  const auto dot = file_name.rfind('.');
  const std::string extension = dot == std::string_view::npos ? std::string() : lower(file_name.substr(dot + 1));
  if (extension == "html") return "text/html; charset=utf-8";
  if (extension == "js") return "text/javascript; charset=utf-8";
  if (extension == "css") return "text/css; charset=utf-8";
  if (extension == "json") return "application/json";
  if (extension == "png") return "image/png";
  if (extension == "svg") return "image/svg+xml";
  if (extension == "ico") return "image/x-icon";
  return "application/octet-stream";
}

std::string etag_from_crc32(const std::string& crc32_hex) { return "\"" + crc32_hex + "\""; }

bool etag_matches(std::string_view header, const std::string& etag) {
  if (etag.empty()) return false;
  header = trim(header);
  if (header == "*") return true;
  std::size_t start = 0;
  while (start <= header.size()) {
    const auto comma = header.find(',', start);
    std::string_view candidate =
        trim(header.substr(start, comma == std::string_view::npos ? header.npos : comma - start));
    if (candidate.substr(0, 2) == "W/") candidate.remove_prefix(2);
    if (candidate == etag) return true;
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return false;
}

}  // namespace scancell::web
