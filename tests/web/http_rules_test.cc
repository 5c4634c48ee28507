#include "web/http_rules.h"

#include <gtest/gtest.h>

namespace scancell::web {
namespace {

TEST(HttpRules, HostMustBeALoopbackOrConfiguredNameWithThePort) {
  const HostRules rules = make_host_rules("127.0.0.1", {"Cell-PC.local"}, 7451);
  EXPECT_TRUE(host_allowed("127.0.0.1:7451", rules));
  EXPECT_TRUE(host_allowed("localhost:7451", rules));
  EXPECT_TRUE(host_allowed("LOCALHOST:7451", rules));
  EXPECT_TRUE(host_allowed("[::1]:7451", rules));
  EXPECT_TRUE(host_allowed("cell-pc.local:7451", rules));
  // DNS rebinding: a foreign name that now resolves to us.
  EXPECT_FALSE(host_allowed("evil.example:7451", rules));
  EXPECT_FALSE(host_allowed("127.0.0.1:7452", rules));
  EXPECT_FALSE(host_allowed("127.0.0.1", rules));
  EXPECT_FALSE(host_allowed("", rules));
  EXPECT_FALSE(host_allowed(":7451", rules));
  EXPECT_FALSE(host_allowed("127.0.0.1:+7451", rules));
  EXPECT_FALSE(host_allowed("[::1:7451", rules));
  // A wildcard listener is not a name.
  EXPECT_FALSE(host_allowed("0.0.0.0:80", make_host_rules("0.0.0.0", {}, 80)));
  EXPECT_TRUE(host_allowed("[::1]:80", make_host_rules("::", {}, 80)));
}

TEST(HttpRules, OriginMustBeAPageOfThisServer) {
  const HostRules rules = make_host_rules("127.0.0.1", {}, 7451);
  EXPECT_TRUE(origin_allowed(std::nullopt, rules));  // not a browser
  EXPECT_TRUE(origin_allowed("http://127.0.0.1:7451", rules));
  EXPECT_TRUE(origin_allowed("http://localhost:7451", rules));
  EXPECT_FALSE(origin_allowed("http://evil.example:7451", rules));
  EXPECT_FALSE(origin_allowed("https://evil.example", rules));
  EXPECT_FALSE(origin_allowed("null", rules));
  EXPECT_FALSE(origin_allowed("http://127.0.0.1:7451/path", rules));
  EXPECT_FALSE(origin_allowed("http://127.0.0.1:80", rules));
  EXPECT_FALSE(origin_allowed("", rules));
}

TEST(HttpRules, ByteRanges) {
  using Kind = ByteRange::Kind;
  auto range = parse_range("bytes=0-9", 100);
  EXPECT_EQ(range.kind, Kind::partial);
  EXPECT_EQ(range.first, 0u);
  EXPECT_EQ(range.last, 9u);
  range = parse_range("bytes=90-", 100);
  EXPECT_EQ(range.kind, Kind::partial);
  EXPECT_EQ(range.first, 90u);
  EXPECT_EQ(range.last, 99u);
  range = parse_range("bytes=90-1000", 100);
  EXPECT_EQ(range.last, 99u);
  range = parse_range("bytes=-10", 100);
  EXPECT_EQ(range.first, 90u);
  EXPECT_EQ(range.last, 99u);
  range = parse_range("bytes=-1000", 100);
  EXPECT_EQ(range.first, 0u);
  EXPECT_EQ(parse_range("bytes=100-", 100).kind, Kind::unsatisfiable);
  EXPECT_EQ(parse_range("bytes=-0", 100).kind, Kind::unsatisfiable);
  EXPECT_EQ(parse_range("bytes=0-", 0).kind, Kind::unsatisfiable);
  // Not a (single, valid) byte range: answered with the whole file.
  EXPECT_EQ(parse_range("bytes=0-1,5-6", 100).kind, Kind::whole);
  EXPECT_EQ(parse_range("items=0-1", 100).kind, Kind::whole);
  EXPECT_EQ(parse_range("bytes=9-2", 100).kind, Kind::whole);
  EXPECT_EQ(parse_range("bytes=x-2", 100).kind, Kind::whole);
  EXPECT_EQ(parse_range("bytes=99999999999999999999-", 100).kind, Kind::whole);
  EXPECT_EQ(parse_range("bytes=-", 100).kind, Kind::whole);
}

TEST(HttpRules, RoutesNameNothingOutsideTheServedFolders) {
  EXPECT_EQ(parse_route("/").kind, Route::Kind::console_file);
  EXPECT_EQ(parse_route("/").file, "index.html");
  EXPECT_EQ(parse_route("/console.js?v=1").file, "console.js");
  EXPECT_EQ(parse_route("/api").kind, Route::Kind::websocket);
  auto route = parse_route("/clouds/12.ply");
  EXPECT_EQ(route.kind, Route::Kind::cloud);
  EXPECT_EQ(route.id, 12);
  EXPECT_EQ(route.extension, "ply");
  EXPECT_EQ(parse_route("/clouds/12").kind, Route::Kind::cloud);
  EXPECT_EQ(parse_route("/clouds/012.ply").kind, Route::Kind::not_found);
  EXPECT_EQ(parse_route("/clouds/-1.ply").kind, Route::Kind::not_found);
  EXPECT_EQ(parse_route("/clouds/99999999999999999999.ply").kind, Route::Kind::not_found);
  route = parse_route("/jobs/3/pictures/report.png");
  EXPECT_EQ(route.kind, Route::Kind::picture);
  EXPECT_EQ(route.id, 3);
  EXPECT_EQ(route.picture_name, "report");
  EXPECT_EQ(parse_route("/jobs/3/pictures/report").kind, Route::Kind::not_found);
  route = parse_route("/three/examples/js/controls/OrbitControls.js");
  EXPECT_EQ(route.kind, Route::Kind::three_js_file);
  EXPECT_EQ(route.file, "examples/js/controls/OrbitControls.js");
  for (const char* hostile : {"/../etc/passwd", "/three/../../etc/passwd", "/%2e%2e/etc/passwd", "/.hidden",
                              "//etc/passwd", "/a//b", "/a\\b", "relative", "", "/three/./three.js", "/a b"}) {
    EXPECT_EQ(parse_route(hostile).kind, Route::Kind::not_found) << hostile;
  }
}

TEST(HttpRules, ETags) {
  const std::string etag = etag_from_crc32("d157d527");
  EXPECT_EQ(etag, "\"d157d527\"");
  EXPECT_TRUE(etag_matches("\"d157d527\"", etag));
  EXPECT_TRUE(etag_matches("W/\"d157d527\"", etag));
  EXPECT_TRUE(etag_matches("\"aaaaaaaa\", \"d157d527\"", etag));
  EXPECT_TRUE(etag_matches("*", etag));
  EXPECT_FALSE(etag_matches("\"aaaaaaaa\"", etag));
  EXPECT_FALSE(etag_matches("\"d157d527\"", ""));
}

}  // namespace
}  // namespace scancell::web
