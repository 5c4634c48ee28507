#include "base/settings_reader.h"

#include <gtest/gtest.h>

namespace scancell::base {
namespace {

using Json = nlohmann::json;

// The refusal's text, or "" when `read` accepted.
template <typename Read>
std::string refusal(Read read) {
  try {
    read();
  } catch (const SettingsError& error) {
    return error.what();
  }
  return {};
}

TEST(SettingsReader, ReadsEachTypeAndLeavesAbsentKeysAlone) {
  const Json settings = {{"host", "192.0.2.1"}, {"port", 5000},          {"fast", true}, {"speed_mm_s", 12.5},
                         {"at_mm", {1, 2, 3}},  {"angles_deg", {0, 90}}, {"mode", "row"}};
  SettingsReader reader(settings, "devices.robot");
  std::string host, mode = "column";
  std::uint16_t port = 1;
  bool fast = false;
  double speed = 0, absent = 7;
  std::array<double, 3> at{};
  std::vector<double> angles;
  reader.text("host", host);
  reader.port("port", port);
  reader.flag("fast", fast);
  reader.number("speed_mm_s", speed, {0, 100}, "mm/s");
  reader.number("absent", absent, {0, 100});
  reader.vector3("at_mm", at);
  reader.numbers("angles_deg", angles, {1, 4}, {-360, 360}, "°");
  reader.choice("mode", mode, {"row", "column"});
  EXPECT_NO_THROW(reader.refuse_unknown());
  EXPECT_EQ(host, "192.0.2.1");
  EXPECT_EQ(port, 5000);
  EXPECT_TRUE(fast);
  EXPECT_DOUBLE_EQ(speed, 12.5);
  EXPECT_DOUBLE_EQ(absent, 7);
  EXPECT_EQ(at, (std::array<double, 3>{1, 2, 3}));
  EXPECT_EQ(angles, (std::vector<double>{0, 90}));
  EXPECT_EQ(mode, "row");
}

TEST(SettingsReader, EveryRefusalIsWhereColonWhat) {
  const Json settings = {{"port", "7450"},  {"speed_mm_s", 1e308},    {"mode", "diagonal"},
                         {"at_mm", {1, 2}}, {"angles_deg", {0, 1e6}}, {"inner", {{"gain", -1}}}};
  SettingsReader reader(settings, "devices.robot");
  std::uint16_t port = 0;
  double speed = 0, gain = 0;
  std::string mode;
  std::array<double, 3> at{};
  std::vector<double> angles;
  EXPECT_EQ(refusal([&] { reader.port("port", port); }),
            "devices.robot.port: is \"7450\"; it must be an integer in 1 … 65535");
  EXPECT_EQ(refusal([&] {
              reader.number("speed_mm_s", speed, {0, 100}, "mm/s");
            }),
            "devices.robot.speed_mm_s: is 1e+308; it must be a number in 0 … 100 mm/s");
  EXPECT_EQ(refusal([&] {
              reader.choice("mode", mode, {"row", "column"});
            }),
            "devices.robot.mode: is \"diagonal\"; it must be one of \"row\", \"column\"");
  EXPECT_EQ(refusal([&] { reader.vector3("at_mm", at); }).rfind("devices.robot.at_mm: is [1,2]", 0), 0u);
  EXPECT_EQ(refusal([&] {
              reader.numbers("angles_deg", angles, {1, 4}, {-360, 360}, "°");
            }),
            "devices.robot.angles_deg[1]: is 1000000.0; it must be a number in -360 … 360 °");
  auto inner = reader.object("inner");
  ASSERT_TRUE(inner);
  EXPECT_EQ(refusal([&] {
              inner->number("gain", gain, {0, 10});
            }),
            "devices.robot.inner.gain: is -1; it must be a number in 0 … 10");
  // Nothing was changed by a refusal.
  EXPECT_EQ(port, 0);
  EXPECT_EQ(speed, 0);
  EXPECT_TRUE(mode.empty());
  EXPECT_TRUE(angles.empty());
}

TEST(SettingsReader, IntegersRefuseFloatsHugeAndNegativeValues) {
  const Json settings = {{"a", 2.5}, {"b", 1e308}, {"c", std::uint64_t{1} << 63}, {"d", -1}, {"e", 3}};
  SettingsReader reader(settings);
  std::int64_t value = 0;
  std::uint64_t unsigned_value = 0;
  for (const char* key : {"a", "b", "c"}) {
    EXPECT_NE(refusal([&] { reader.integer(key, value, {0, 1000}); }), "") << key;
  }
  EXPECT_EQ(refusal([&] { reader.unsigned_integer("d", unsigned_value, 0, 10); }),
            "d: is -1; it must be an integer in 0 … 10");
  reader.integer("e", value, {0, 10});
  EXPECT_EQ(value, 3);
}

TEST(SettingsReader, UnknownKeysAreRefusedWithTheAllowedOnesListed) {
  const Json settings = {{"hots", "192.0.2.1"}, {"port", 5000}};
  SettingsReader reader(settings, "devices.robot");
  std::string host;
  std::uint16_t port = 0;
  reader.text("host", host);
  reader.port("port", port);
  EXPECT_EQ(refusal([&] { reader.refuse_unknown(); }), "devices.robot.hots: unknown key (allowed: host, port)");
  EXPECT_EQ(reader.unknown_keys(), std::vector<std::string>{"devices.robot.hots"});
  const Json two = {{"x", 1}, {"y", 2}, {"z", 3}};
  EXPECT_EQ(refusal([&] { SettingsReader(two).allow_only({"x"}); }), "unknown keys 'y', 'z' (allowed: x)");
  EXPECT_EQ(refusal([] { SettingsReader(Json::array(), "cell"); }), "cell: is []; it must be a JSON object");
}

TEST(SettingsReader, NestedRefusalTakesTheOuterPath) {
  const SettingsError inner("port", "is 0");
  EXPECT_STREQ(inner.nested_in("devices.robot").what(), "devices.robot.port: is 0");
  EXPECT_EQ(json_path("passes", 3), "passes[3]");
  EXPECT_EQ(json_path("", "speed_mm_s"), "speed_mm_s");
}

}  // namespace
}  // namespace scancell::base
