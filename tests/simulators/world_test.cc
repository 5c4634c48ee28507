#include "simulators/world.h"

#include <gtest/gtest.h>

#include <fstream>

#include "optics/laser_plane.h"
#include "support/temp_directory.h"
#include "testing_scene.h"

namespace scancell::simulators {
namespace {

using geometry::Isometry3;
using geometry::Vector3;

TEST(SceneConfig, EmptyObjectIsTheDefaultSceneAndTheShippedFileLoads) {
  const SceneConfig defaults = SceneConfig::from_json(Json::object());
  EXPECT_EQ(defaults.objects.size(), SceneConfig().objects.size());
  EXPECT_NEAR(defaults.flange_from_scanner.translation().x(), 527.215, 1e-9);
  EXPECT_TRUE(geometry::is_proper_rotation(defaults.flange_from_scanner.linear()));
  const SceneConfig shipped = SceneConfig::load(std::string(SCANCELL_SOURCE_DIR) + "/config/simulated-scene.json");
  EXPECT_EQ(shipped.objects.size(), defaults.objects.size());
  EXPECT_EQ(shipped.turntable.port, 1502);
  EXPECT_EQ(shipped.stage.port, 1503);
  EXPECT_EQ(shipped.abb_command_port, 5000);
}

TEST(SceneConfig, BadValuesAreRefusedWithTheirKey) {
  const auto message = [](const Json& json) {
    try {
      SceneConfig::from_json(json);
    } catch (const std::invalid_argument& error) {
      return std::string(error.what());
    }
    return std::string();
  };
  EXPECT_NE(message({{"time_scale", -1}}).find("time_scale"), std::string::npos);
  EXPECT_NE(message({{"robot", {{"max_speed_mm_s", "fast"}}}}).find("robot.max_speed_mm_s"), std::string::npos);
  EXPECT_NE(message({{"objects", {{{"name", "x"}, {"kind", "cube"}}}}}).find("objects[0].kind"), std::string::npos);
  EXPECT_NE(message({{"scanner", {{"flange_from_scanner", {{"rotation", {{1, 0, 0}, {0, 1, 0}, {0, 0, -1}}}}}}}})
                .find("left-handed"),
            std::string::npos);
  EXPECT_NE(message({{"turntable", {{"direction", 2}}}}).find("turntable.direction"), std::string::npos);
}

TEST(World, StripeOfTheFixedSphereTriangulatesOntoItInTheBaseFrame) {
  SceneConfig scene = testing::quiet_scene();
  WorldClock clock = WorldClock::manual();
  World world(scene, clock);
  const std::size_t sphere_index = testing::object_index(scene, "fixed_sphere");
  const Vector3 centre = world.base_from_object(sphere_index, 0.0).translation();
  ASSERT_TRUE(testing::move_scanner_to_look_at(world, clock, centre, 0.45 * 15.38));

  std::vector<std::uint8_t> image(1280 * 1024);
  const double t = clock.now_s();
  const auto drawn = world.render(t, FrameExposure{}, ImageView{image.data(), 1280, 1024, 0, 0});
  ASSERT_GT(drawn.size(), 200u);
  // Triangulate the image with the true calibration and the pose the controller reports.
  const Isometry3 base_from_flange = geometry::isometry_from_abb_pose(world.robot().sample(t).pose);
  const Isometry3 base_from_scanner = base_from_flange * scene.flange_from_scanner;
  const auto peaks = testing::row_peaks(image, 1280, 1024);
  ASSERT_GT(peaks.size(), 200u);
  double worst = 0;
  for (const auto& peak : peaks) {
    const auto point = optics::triangulate(world.camera_model(), scene.laser_plane, peak);
    ASSERT_TRUE(point);
    worst = std::max(worst, std::abs(((base_from_scanner * *point) - centre).norm() - 15.38));
  }
  EXPECT_LT(worst, 0.01);
}

TEST(World, TableObjectsTurnWithTheDriveAndTheGear) {
  SceneConfig scene = testing::quiet_scene();
  scene.turntable.angle_error_amplitude_deg = 0.0;
  WorldClock clock = WorldClock::manual();
  World world(scene, clock);
  const std::size_t sphere = testing::object_index(scene, "table_sphere");
  const Vector3 before = world.base_from_object(sphere, 0.0).translation();
  // 90° = 900000 / 4 pulses through the 90:1 gear, commanded as a PR0 absolute move.
  SimulatedAxis& drive = world.turntable();
  ASSERT_EQ(drive.write_register(0x6200, 0x01, 0.0), 0);
  ASSERT_EQ(drive.write_register(0x6201, 0x0003, 0.0), 0);
  ASSERT_EQ(drive.write_register(0x6202, 0x6EE8, 0.0), 0);  // 225000 = 0x00036EE8
  ASSERT_EQ(drive.write_register(0x6203, 1000, 0.0), 0);
  ASSERT_EQ(drive.write_register(0x6002, 0x10, 0.0), 0);
  EXPECT_NEAR(geometry::degrees_from_radians(world.table_angle_rad(100.0)), 90.0, 1e-9);
  const Vector3 after = world.base_from_object(sphere, 100.0).translation();
  const Isometry3 table = scene.turntable.base_from_table;
  const Vector3 expected = table * (geometry::rotation_about_z(geometry::kPi / 2) * (table.inverse() * before));
  EXPECT_LT((after - expected).norm(), 1e-9);
}

TEST(World, GroundTruthHasEveryTrueParameterAndTheMouldMesh) {
  scancell::testing::TempDirectory directory("scancell-sim-truth");
  WorldClock clock = WorldClock::manual();
  World world(SceneConfig(), clock);
  world.write_ground_truth(directory.path(), 0.0);
  std::ifstream file(directory / "ground_truth.json");
  const Json truth = Json::parse(file);
  for (const char* key : {"flange_from_scanner", "camera", "laser_plane", "robot", "turntable", "stage", "objects"}) {
    EXPECT_TRUE(truth.contains(key)) << key;
  }
  EXPECT_NEAR(truth["ball_bar_length_mm"].get<double>(), 300.0, 1e-9);
  EXPECT_NEAR(truth["flange_from_scanner"]["translation_mm"][0].get<double>(), 527.215, 1e-9);
  EXPECT_TRUE(std::filesystem::exists(directory / "mould.ply"));
  EXPECT_GT(std::filesystem::file_size(directory / "mould.ply"), 100000u);
}

}  // namespace
}  // namespace scancell::simulators
