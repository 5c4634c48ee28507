#pragma once
// The HTTP server's request rules, kept apart from Boost.Beast so that the tests and the fuzzer
// (fuzz/http_request_fuzzer.cc) check them directly: which Host and Origin a request may carry, which
// byte range it asks for, and what its path names. Every function takes untrusted text and never throws.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace scancell::web {

// The names a request may reach the daemon by. A browser page that a DNS-rebinding attack loads from
// evil.example (now resolving to 127.0.0.1) sends `Host: evil.example:PORT`; refusing every Host that is not
// one of these names keeps such a page from reading anything, and the same list bounds which pages
// (Origin) may open the WebSocket, so a cross-site page cannot use the API at all.
struct HostRules {
  std::vector<std::string> names;  // lower case: localhost, 127.0.0.1, [::1], the configured host, extras
  std::uint16_t port = 0;          // the port the server is bound to; Host and Origin must name it
};

// `localhost`, `127.0.0.1`, `[::1]`, the listening host (unless it is a wildcard such as 0.0.0.0 or ::)
// and `extra_names` (web.allowed_hosts), all lower case, IPv6 literals in brackets.
HostRules make_host_rules(const std::string& listen_host, const std::vector<std::string>& extra_names,
                          std::uint16_t port);

// `Host: name:port` with a name of the rules and exactly their port (case-insensitive name).
bool host_allowed(std::string_view host_header, const HostRules& rules);

// `Origin: http://name:port` (a page served by this server). An absent Origin is allowed: browsers send
// one on every WebSocket handshake, so only non-browser clients (which hold the token anyway) omit it.
bool origin_allowed(std::optional<std::string_view> origin_header, const HostRules& rules);

// One byte range of a file of `file_bytes` (RFC 9110 §14). Several ranges in one header are answered
// with the whole file (a server may ignore Range), so `whole` covers them and a header that is not a
// byte range at all.
struct ByteRange {
  enum class Kind { whole, partial, unsatisfiable } kind = Kind::whole;
  std::uint64_t first = 0;  // partial: first byte sent
  std::uint64_t last = 0;   // partial: last byte sent (inclusive)
};
ByteRange parse_range(std::string_view range_header, std::uint64_t file_bytes);

// What a request path names. Query strings are ignored; a path with '%', a backslash, a "." or ".."
// segment, or any byte outside [A-Za-z0-9._/-] names nothing (404), so no file outside the served
// folders can be named however the path is written.
struct Route {
  enum class Kind { not_found, console_file, three_js_file, cloud, picture, websocket } kind = Kind::not_found;
  std::string file;          // console_file / three_js_file: path below the folder ("index.html")
  std::int64_t id = 0;       // cloud: cloud id; picture: job id
  std::string extension;     // cloud: "ply" etc. ("" when the path has none)
  std::string picture_name;  // picture: "report", "stripe", "preview", …
};
Route parse_route(std::string_view target);

// Content-Type for a served file name ("application/octet-stream" when unknown).
std::string content_type_for(std::string_view file_name);

// An ETag from a CRC-32 of 8 hex digits: "\"d157d527\"" (strong: the CRC is of the exact bytes served).
std::string etag_from_crc32(const std::string& crc32_hex);

// True when an If-None-Match or If-Range value names `etag` ("*" matches any; W/ prefixes are compared
// weakly, as RFC 9110 asks for If-None-Match).
bool etag_matches(std::string_view header, const std::string& etag);

}  // namespace scancell::web
