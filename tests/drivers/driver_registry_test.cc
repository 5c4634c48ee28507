#include "drivers/driver_registry.h"

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include "drivers/device_error.h"

namespace scancell::drivers {
namespace {

// An axis that records the settings it was made with; every device call is refused (the registry test
// needs no device).
class RecordingAxis final : public Axis {
 public:
  RecordingAxis(const std::string& name, nlohmann::json settings) : Axis(name), settings_(std::move(settings)) {}
  const nlohmann::json& settings() const { return settings_; }
  void connect(Deadline) override { refuse(); }
  void disconnect() override {}
  DeviceState state() const override { return DeviceState::disconnected; }
  std::string state_detail() const override { return {}; }
  AxisKind kind() const override { return AxisKind::rotary; }
  MoveId start_move(double, double, Deadline) override { refuse(); }
  AxisMoveResult wait_move(MoveId, Deadline) override { refuse(); }
  void stop(Deadline) override { refuse(); }
  void home(Deadline) override { refuse(); }
  void set_zero(Deadline) override { refuse(); }
  void clear_alarm(Deadline) override { refuse(); }
  AxisStatus status(Deadline) override { refuse(); }

 private:
  [[noreturn]] void refuse() const { throw DeviceError(name(), DeviceErrorKind::not_connected, "test axis"); }
  nlohmann::json settings_;
};

TEST(DriverRegistry, PicksTheFactoryByDriverAndPassesTheRest) {
  DriverRegistry registry;
  registry.add_axis_driver("recording", [](const std::string& name, const nlohmann::json& settings) {
    if (settings.contains("bad")) throw std::invalid_argument("'bad' is bad");
    return std::make_unique<RecordingAxis>(name, settings);
  });
  auto axis = registry.make_axis("turntable", {{"driver", "recording"}, {"host", "127.0.0.1"}});
  auto* recording = dynamic_cast<RecordingAxis*>(axis.get());
  ASSERT_NE(recording, nullptr);
  EXPECT_EQ(axis->name(), "turntable");
  EXPECT_EQ(recording->settings(), nlohmann::json({{"host", "127.0.0.1"}}));

  try {
    registry.make_axis("stage", {{"driver", "recording"}, {"bad", 1}});
    FAIL() << "bad settings accepted";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("devices.stage: 'bad' is bad"), std::string::npos) << error.what();
  }
}

TEST(DriverRegistry, UnknownDriverNamesTheKnownOnes) {
  DriverRegistry registry;
  registry.add_axis_driver("recording", [](const std::string& name, const nlohmann::json& settings) {
    return std::make_unique<RecordingAxis>(name, settings);
  });
  try {
    registry.make_axis("turntable", {{"driver", "modbsu"}});
    FAIL() << "unknown driver accepted";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("known: recording"), std::string::npos) << error.what();
  }
  // No "driver" key means "simulated", which this registry does not have.
  EXPECT_THROW(registry.make_axis("turntable", nlohmann::json::object()), std::invalid_argument);
  EXPECT_THROW(registry.make_camera("camera", {{"driver", "recording"}}), std::invalid_argument);
  EXPECT_THROW(registry.make_axis("turntable", nlohmann::json::array()), std::invalid_argument);
}

TEST(DriverRegistry, RefusesTwoFactoriesOfOneName) {
  DriverRegistry registry;
  auto factory = [](const std::string& name, const nlohmann::json& settings) {
    return std::make_unique<RecordingAxis>(name, settings);
  };
  registry.add_axis_driver("recording", factory);
  EXPECT_THROW(registry.add_axis_driver("recording", factory), std::invalid_argument);
  EXPECT_EQ(registry.axis_drivers(), std::vector<std::string>{"recording"});
}

TEST(DeviceError, CarriesDeviceKindAndCode) {
  DeviceError error("robot", DeviceErrorKind::refused, "target unreachable", -4);
  EXPECT_EQ(error.device(), "robot");
  EXPECT_EQ(error.kind(), DeviceErrorKind::refused);
  EXPECT_EQ(error.code(), -4);
  EXPECT_STREQ(error.what(), "robot: refused: target unreachable");
}

}  // namespace
}  // namespace scancell::drivers
