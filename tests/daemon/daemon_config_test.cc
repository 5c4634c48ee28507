#include "daemon/daemon_config.h"

#include <gtest/gtest.h>

#include <fstream>

#include "support/temp_directory.h"

namespace scancell::daemon {
namespace {

using Json = nlohmann::json;

TEST(DaemonConfig, EmptyObjectGivesTheDefaults) {
  const LoadedConfig loaded = parse_daemon_config(Json::object());
  EXPECT_EQ(loaded.config.api.host, "127.0.0.1");
  EXPECT_EQ(loaded.config.api.port, 7450);
  EXPECT_EQ(loaded.config.camera.driver, "none");
  EXPECT_TRUE(loaded.warnings.empty());
}

TEST(DaemonConfig, TheShippedFilesLoadWithoutWarnings) {
  for (const char* name : {"/config/scancelld.json", "/config/simulated-cell.json"}) {
    const LoadedConfig shipped = load_daemon_config(std::string(SCANCELL_SOURCE_DIR) + name);
    EXPECT_TRUE(shipped.warnings.empty()) << name << ": " << shipped.warnings.front();
    // The installed config spells out the built-in API defaults.
    if (std::string(name) == "/config/scancelld.json") {
      EXPECT_EQ(to_json(shipped.config)["api"], to_json(parse_daemon_config(Json::object()).config)["api"]);
    }
  }
}

TEST(DaemonConfig, WrongTypesAndRangesNameTheKey) {
  auto message = [](const Json& document) {
    try {
      parse_daemon_config(document);
    } catch (const std::invalid_argument& error) {
      return std::string(error.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({{"api", {{"port", "7450"}}}}).find("api.port:"), std::string::npos);
  EXPECT_NE(message({{"api", {{"port", 70000}}}}).find("api.port:"), std::string::npos);
  EXPECT_NE(message({{"api", {{"port", -1}}}}).find("api.port:"), std::string::npos);
  EXPECT_NE(message({{"api", 5}}).find("api:"), std::string::npos);
  EXPECT_NE(message({{"log_level", "loud"}}).find("log_level:"), std::string::npos);
  EXPECT_NE(message({{"devices", {{"robot", {{"driver", "kuka"}}}}}}).find("devices.robot.driver:"), std::string::npos);
  EXPECT_NE(message(Json::array()).find("JSON object"), std::string::npos);
}

TEST(DaemonConfig, UnknownKeysAreWarnings) {
  const LoadedConfig loaded = parse_daemon_config({{"api", {{"prot", 1}}}, {"colour", "red"}});
  ASSERT_EQ(loaded.warnings.size(), 2u);
  EXPECT_NE(loaded.warnings[0].find("api.prot"), std::string::npos);
}

TEST(DaemonConfig, DeviceSettingsAreKeptForTheDriver) {
  const LoadedConfig loaded =
      parse_daemon_config({{"devices", {{"robot", {{"driver", "abb"}, {"host", "192.0.2.1"}}}}}});
  EXPECT_EQ(loaded.config.robot.driver, "abb");
  EXPECT_EQ(loaded.config.robot.settings["host"], "192.0.2.1");
}

TEST(DaemonConfig, FileErrorsNameTheFile) {
  testing::TempDirectory directory;
  const std::string path = (directory / "bad.json").string();
  std::ofstream(path) << "{ \"api\": { \"port\": 1, }";
  try {
    load_daemon_config(path);
    FAIL() << "expected an error";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find(path), std::string::npos);
    EXPECT_NE(std::string(error.what()).find("not valid JSON"), std::string::npos);
  }
  EXPECT_THROW(load_daemon_config((directory / "missing.json").string()), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::daemon
