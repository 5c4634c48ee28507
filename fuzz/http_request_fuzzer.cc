// Fuzzes what a web client's bytes go through in scancelld's HTTP server (src/web) before any file or
// method is touched: Boost.Beast's request parser with the server's limits (web.max_header_bytes 8 KiB,
// a 64 KiB body), requests one after another on one connection (keep-alive, pipelined), and the server's
// own rules on each parsed request (web/http_rules.h: Host, Origin, the route, Range, If-None-Match).
//
// Checks besides ASan/UBSan: the stream parsed in one piece and cut in two at an input-chosen byte gives
// the same requests (the server reads in whatever pieces the socket gives). How the stream ends is not
// compared: Beast finds some errors in an unfinished header only when the bytes after them are in the same
// read, so one read may end in an error where two wait for more (found by the first run: the saved input
// fuzz/http_corpus/early-error-or-waiting); either way no request comes of those bytes, and a header that
// never completes meets the idle deadline; a route never names a file
// with an empty, "." or ".." segment or outside [A-Za-z0-9._/-]; a partial range lies inside the file.
// fuzz/README.md: how to run it.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include "web/http_rules.h"

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
using scancell::web::ByteRange;
using scancell::web::Route;

constexpr std::size_t kMaxHeaderBytes = 8 * 1024;  // WebOptions::max_header_bytes' default
constexpr std::size_t kMaxBodyBytes = 64 * 1024;   // WebOptions::max_body_bytes' default
constexpr int kMaxRequests = 16;

void check(bool condition, const char* what) {
  if (!condition) {
    std::fprintf(stderr, "http_request_fuzzer: invariant broken: %s\n", what);
    std::abort();
  }
}

std::string text(beast::string_view view) { return std::string(view.data(), view.size()); }

// The server's rules on one request; returns a summary so that two parses can be compared.
std::string apply_rules(const http::request<http::string_body>& request, std::uint64_t file_bytes) {
  static const scancell::web::HostRules rules = scancell::web::make_host_rules("127.0.0.1", {"cell.local"}, 7451);
  std::string summary = text(request.method_string()) + " " + text(request.target()) + "\n";
  summary += scancell::web::host_allowed(text(request[http::field::host]), rules) ? "host ok\n" : "host refused\n";
  const auto origin = request.find(http::field::origin);
  const std::string origin_text = origin == request.end() ? std::string() : text(origin->value());
  const bool origin_ok = scancell::web::origin_allowed(
      origin == request.end() ? std::nullopt : std::optional<std::string_view>(origin_text), rules);
  summary += origin_ok ? "origin ok\n" : "origin refused\n";
  const Route route = scancell::web::parse_route(text(request.target()));
  summary += std::to_string(static_cast<int>(route.kind)) + " " + route.file + " " + std::to_string(route.id) + "\n";
  if (route.kind == Route::Kind::console_file || route.kind == Route::Kind::three_js_file) {
    check(!route.file.empty() && route.file.front() != '/', "a served file's path is relative and not empty");
    std::size_t start = 0;
    while (true) {
      const auto slash = route.file.find('/', start);
      const std::string segment =
          route.file.substr(start, slash == std::string::npos ? std::string::npos : slash - start);
      check(!segment.empty() && segment.front() != '.', "no empty, '.' or '..' segment in a served path");
      if (slash == std::string::npos) break;
      start = slash + 1;
    }
    for (char c : route.file) {
      check(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-' || c == '/',
            "a served path has safe bytes only");
    }
  }
  if (route.kind == Route::Kind::cloud || route.kind == Route::Kind::picture) check(route.id > 0, "ids are positive");
  const ByteRange range = scancell::web::parse_range(text(request[http::field::range]), file_bytes);
  if (range.kind == ByteRange::Kind::partial) {
    check(range.first <= range.last && range.last < file_bytes, "a partial range lies inside the file");
  }
  summary += std::to_string(static_cast<int>(range.kind)) + " " + std::to_string(range.first) + "-" +
             std::to_string(range.last) + "\n";
  summary += scancell::web::etag_matches(text(request[http::field::if_none_match]), "\"0badf00d\"") ? "match\n" : "\n";
  return summary;
}

// Parses requests from `pieces` (fed in order, as reads from a socket) the way the server does: the bytes
// of each read appended to one buffer, a fresh parser for each request, the bytes a request did not use
// kept for the next one (keep-alive, pipelining); stops at the first error, which ends a connection.
std::unique_ptr<http::request_parser<http::string_body>> make_parser() {
  auto parser = std::make_unique<http::request_parser<http::string_body>>();
  parser->header_limit(kMaxHeaderBytes);
  parser->body_limit(kMaxBodyBytes);
  parser->eager(true);
  return parser;
}

std::string parse_stream(const std::vector<std::string_view>& pieces, std::uint64_t file_bytes) {
  std::string summary;
  std::string buffer;
  int requests = 0;
  auto parser = make_parser();
  for (const std::string_view piece : pieces) {
    buffer.append(piece.data(), piece.size());
    while (!buffer.empty()) {
      beast::error_code error;
      const std::size_t used = parser->put(boost::asio::buffer(buffer), error);
      buffer.erase(0, used);
      if (error == http::error::need_more) break;
      if (error) return summary + "end\n";
      if (parser->is_done()) {
        summary += apply_rules(parser->get(), file_bytes);
        if (++requests == kMaxRequests) return summary + "enough\n";
        parser = make_parser();
      } else if (used == 0) {
        break;
      }
    }
  }
  return summary + "end\n";
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 4) return 0;
  // The first bytes choose the cut and the file size the Range rules see; the rest is the stream.
  const std::size_t cut_choice = data[0] | (data[1] << 8);
  const std::uint64_t file_bytes = std::uint64_t{data[2]} << (data[3] % 40);
  const std::string_view stream(reinterpret_cast<const char*>(data) + 4, size - 4);
  const std::size_t cut = stream.empty() ? 0 : cut_choice % (stream.size() + 1);
  const std::string whole = parse_stream({stream}, file_bytes);
  const std::string split = parse_stream({stream.substr(0, cut), stream.substr(cut)}, file_bytes);
  check(whole == split, "the same requests whether the stream comes in one piece or two");
  return 0;
}

#ifdef SCANCELL_HTTP_REPLAY_MAIN
// The normal build's replay of the saved inputs (no libFuzzer).
#include "replay_inputs.h"

int main(int argc, char** argv) {
  const auto count = scancell::fuzz::replay_inputs(argc, argv);
  if (!count) return 2;
  std::printf("replayed %zu inputs through the HTTP request harness\n", *count);
  return *count > 0 ? 0 : 1;
}
#endif
