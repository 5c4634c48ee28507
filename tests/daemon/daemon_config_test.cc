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

TEST(DaemonConfig, TheWebServerIsOffUnlessConfigured) {
  EXPECT_FALSE(parse_daemon_config(Json::object()).config.web.enabled);
  const LoadedConfig on = parse_daemon_config({{"web", Json::object()}});
  EXPECT_TRUE(on.config.web.enabled);
  EXPECT_EQ(on.config.web.host, "127.0.0.1");
  EXPECT_EQ(on.config.web.port, 7451);
  EXPECT_TRUE(on.warnings.empty());
  const LoadedConfig set = parse_daemon_config(
      {{"web", {{"enabled", false}, {"port", 0}, {"allowed_hosts", {"cell-pc.local"}}, {"max_connections", 8}}}});
  EXPECT_FALSE(set.config.web.enabled);
  EXPECT_EQ(set.config.web.port, 0);
  EXPECT_EQ(set.config.web.allowed_hosts, std::vector<std::string>{"cell-pc.local"});
  EXPECT_EQ(set.config.web.max_connections, 8u);
  // to_json and back keeps it.
  EXPECT_EQ(to_json(parse_daemon_config(to_json(set.config)).config)["web"], to_json(set.config)["web"]);
  auto message = [](const Json& document) {
    try {
      parse_daemon_config(document);
    } catch (const std::invalid_argument& error) {
      return std::string(error.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({{"web", {{"enabled", 1}}}}).find("web.enabled:"), std::string::npos);
  EXPECT_NE(message({{"web", {{"allowed_hosts", "cell-pc"}}}}).find("web.allowed_hosts:"), std::string::npos);
  EXPECT_NE(message({{"web", {{"allowed_hosts", {""}}}}}).find("web.allowed_hosts:"), std::string::npos);
  EXPECT_NE(message({{"web", {{"max_header_bytes", 10}}}}).find("web.max_header_bytes:"), std::string::npos);
  EXPECT_NE(parse_daemon_config({{"web", {{"prot", 1}}}}).warnings.at(0).find("web.prot"), std::string::npos);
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
