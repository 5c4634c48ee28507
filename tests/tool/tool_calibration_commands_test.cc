// scancell-tool's calibration subcommands end to end on generated dataset files: calibrate-tcp,
// calibrate-turntable, reconstruct, fit-sphere, checked against the generator's truth.
#include <sys/wait.h>

#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "calib/calibration_dataset.h"
#include "calib/dataset_json.h"
#include "calib/sphere_pose_planner.h"
#include "calib/synthetic_sphere_scan.h"
#include "scan/scan_recording.h"
#include "support/child_process.h"
#include "support/temp_directory.h"

namespace scancell {
namespace {

using geometry::Isometry3;
using geometry::Vector3;

constexpr double kRadiusMm = 15.38;

int run_tool(const std::vector<std::string>& arguments, const testing::TempDirectory& directory) {
  std::vector<std::string> argv = {std::string(SCANCELL_BINARY_DIR) + "/src/tool/scancell-tool"};
  argv.insert(argv.end(), arguments.begin(), arguments.end());
  testing::ChildProcess child(argv, (directory / "tool.log").string());
  const auto status = child.wait(std::chrono::seconds(60));
  if (!status || !WIFEXITED(*status)) return -1;
  return WEXITSTATUS(*status);
}

nlohmann::json read_json(const std::filesystem::path& path) { return nlohmann::json::parse(std::ifstream(path)); }

void write_text(const std::filesystem::path& path, const std::string& text) { std::ofstream(path) << text; }

TEST(ToolCalibrationCommands, TcpTurntableReconstructAndFitSphere) {
  testing::TempDirectory directory;
  std::mt19937_64 rng(31);
  const auto scanner = calib::SyntheticScannerModel::paper_like();
  const Isometry3 truth = calib::paper_flange_from_scanner();
  const calib::SphereScanNoise noise{0.01, 0.02, 0.0};

  // 1. TCP dataset from the planner's poses.
  const Vector3 fixed_sphere(1250.0, 150.0, 450.0);
  const auto plan = calib::plan_tcp_poses(fixed_sphere, kRadiusMm, truth, scanner);
  ASSERT_TRUE(plan.ok) << plan.message;
  calib::TcpDataset tcp;
  tcp.sphere_radius_mm = kRadiusMm;
  tcp.observations = calib::tcp_observations(
      calib::simulate_sphere_scan(scanner, truth, fixed_sphere, kRadiusMm, plan.base_from_flange, noise, 1, rng));
  write_text(directory / "tcp_dataset.json", calib::tcp_dataset_to_json(tcp));
  ASSERT_EQ(run_tool({"calibrate-tcp", (directory / "tcp_dataset.json").string(), "--output",
                      (directory / "tcp.json").string()},
                     directory),
            0);
  const auto tcp_result = read_json(directory / "tcp.json");
  EXPECT_EQ(tcp_result["status"], "ok");
  const Isometry3 calibrated = calib::pose_from_json(tcp_result["flange_from_scanner"], "tcp.json");
  EXPECT_LT(geometry::difference(calibrated, truth).translation_mm, 0.1);

  // 2. Turntable dataset (two-sphere fixture, 0/120/240°) with the calibrated TCP.
  calib::SyntheticTurntableScene table;
  table.base_from_table =
      calib::base_from_table_from_axis(Vector3(256.478, 1532.271, 694.253), Vector3(-0.0695, -0.1533, 0.9857));
  table.sphere_radius_mm = kRadiusMm;
  table.sphere_centers_table_mm = {Vector3(80.0, 0.0, 20.0), Vector3(-35.0, 55.0, 121.2)};
  table.commanded_angles_rad = {0.0, geometry::radians_from_degrees(120.0), geometry::radians_from_degrees(240.0)};
  calib::TurntableDataset turntable;
  turntable.sphere_radius_mm = kRadiusMm;
  turntable.flange_from_scanner = calibrated;
  turntable.observations = calib::simulate_turntable_scan(scanner, truth, table, 9, noise, rng);
  write_text(directory / "table_dataset.json", calib::turntable_dataset_to_json(turntable));
  ASSERT_EQ(run_tool({"calibrate-turntable", (directory / "table_dataset.json").string(), "--output",
                      (directory / "table.json").string()},
                     directory),
            0);
  const auto table_result = read_json(directory / "table.json");
  const Vector3 axis(table_result["axis_direction_base"][0], table_result["axis_direction_base"][1],
                     table_result["axis_direction_base"][2]);
  EXPECT_GT(axis.dot(table.base_from_table.linear().col(2)), std::cos(1e-3));

  // 3. A recording of one sphere at 0/120/240° → reconstruct → fit-sphere: back at its θ = 0 position.
  calib::SyntheticTurntableScene object = table;
  object.sphere_centers_table_mm = {Vector3(30.0, -40.0, 45.0)};
  scan::ScanRecording recording;
  for (const auto& observation : calib::simulate_turntable_scan(scanner, truth, object, 11, noise, rng)) {
    recording.profiles.push_back(
        {0.0, observation.table_angle_rad, observation.base_from_flange, observation.points_scanner_mm, {}});
  }
  write_text(directory / "recording.json", scan::scan_recording_to_json(recording));
  ASSERT_EQ(
      run_tool({"reconstruct", (directory / "recording.json").string(), "--tcp", (directory / "tcp.json").string(),
                "--turntable", (directory / "table.json").string(), "--output", (directory / "cloud.ply").string()},
               directory),
      0);
  ASSERT_EQ(
      run_tool({"fit-sphere", (directory / "cloud.ply").string(), "--output", (directory / "sphere.json").string()},
               directory),
      0);
  const auto sphere = read_json(directory / "sphere.json");
  const Vector3 centre(sphere["center_mm"][0], sphere["center_mm"][1], sphere["center_mm"][2]);
  EXPECT_LT((centre - object.base_from_table * object.sphere_centers_table_mm[0]).norm(), 0.1);
  EXPECT_NEAR(sphere["radius_mm"].get<double>(), kRadiusMm, 0.05);
  EXPECT_LT(sphere["rms_residual_mm"].get<double>(), 0.05);
}

TEST(ToolCalibrationCommands, RefusedPoseSetAndBadFilesExitWithOne) {
  testing::TempDirectory directory;
  std::mt19937_64 rng(32);
  const auto scanner = calib::SyntheticScannerModel::paper_like();
  const Isometry3 truth = calib::paper_flange_from_scanner();
  calib::TcpPosePlanOptions pure_translation;
  pure_translation.max_yaw_deg = 0.0;
  pure_translation.min_tilt_deg = pure_translation.max_tilt_deg = 0.0;
  const Vector3 fixed_sphere(1250.0, 150.0, 450.0);
  const auto plan = calib::plan_tcp_poses(fixed_sphere, kRadiusMm, truth, scanner, pure_translation);
  EXPECT_FALSE(plan.ok);
  calib::TcpDataset tcp;
  tcp.sphere_radius_mm = kRadiusMm;
  tcp.observations = calib::tcp_observations(
      calib::simulate_sphere_scan(scanner, truth, fixed_sphere, kRadiusMm, plan.base_from_flange, {}, 1, rng));
  write_text(directory / "degenerate.json", calib::tcp_dataset_to_json(tcp));
  EXPECT_EQ(run_tool({"calibrate-tcp", (directory / "degenerate.json").string(), "--output",
                      (directory / "out.json").string()},
                     directory),
            1);
  const auto refused = read_json(directory / "out.json");
  EXPECT_EQ(refused["status"], "pure translation");
  EXPECT_FALSE(refused.contains("flange_from_scanner"));

  write_text(directory / "broken.json", R"({"sphere_radius_mm": 15.38, "observations": [{"flange_pose": {"x": 1}}]})");
  EXPECT_EQ(run_tool({"calibrate-tcp", (directory / "broken.json").string()}, directory), 1);
  std::ifstream log(directory / "tool.log");
  const std::string message((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(message.find("observations[0]"), std::string::npos) << message;
  EXPECT_EQ(run_tool({"fit-sphere"}, directory), 2);
  EXPECT_EQ(
      run_tool({"reconstruct", (directory / "broken.json").string(), "--output", "x.obj", "--tcp", "t"}, directory), 2);
}

TEST(ToolCalibrationCommands, WrongSphereRadiusIsRefusedAndEstimateRadiusFindsIt) {
  testing::TempDirectory directory;
  std::mt19937_64 rng(33);
  const auto scanner = calib::SyntheticScannerModel::paper_like();
  const Isometry3 truth = calib::paper_flange_from_scanner();
  const Vector3 fixed_sphere(1250.0, 150.0, 450.0);
  const auto plan = calib::plan_tcp_poses(fixed_sphere, kRadiusMm, truth, scanner);
  ASSERT_TRUE(plan.ok) << plan.message;
  calib::TcpDataset tcp;
  tcp.sphere_radius_mm = 1.1 * kRadiusMm;  // the dataset states a radius 10 % too large
  tcp.observations = calib::tcp_observations(calib::simulate_sphere_scan(
      scanner, truth, fixed_sphere, kRadiusMm, plan.base_from_flange, {0.01, 0.02, 0.0}, 1, rng));
  write_text(directory / "tcp_dataset.json", calib::tcp_dataset_to_json(tcp));
  EXPECT_EQ(run_tool({"calibrate-tcp", (directory / "tcp_dataset.json").string(), "--output",
                      (directory / "refused.json").string()},
                     directory),
            1);
  const auto refused = read_json(directory / "refused.json");
  EXPECT_EQ(refused["status"], "residual too large");
  EXPECT_FALSE(refused.contains("flange_from_scanner"));
  EXPECT_GT(refused["residual_noise_ratio"].get<double>(), 10.0);
  {
    std::ifstream log(directory / "tool.log");
    const std::string message((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
    EXPECT_NE(message.find("the sphere radius (16.92 mm) may be wrong"), std::string::npos) << message;
    EXPECT_NE(message.find("--estimate-radius"), std::string::npos) << message;
  }
  ASSERT_EQ(run_tool({"calibrate-tcp", (directory / "tcp_dataset.json").string(), "--estimate-radius", "--output",
                      (directory / "tcp.json").string()},
                     directory),
            0);
  const auto result = read_json(directory / "tcp.json");
  EXPECT_EQ(result["status"], "ok");
  EXPECT_EQ(result["radius_estimated"], true);
  EXPECT_NEAR(result["sphere_radius_mm"].get<double>(), kRadiusMm, 0.005);
  EXPECT_LT(result["radius_sigma_mm"].get<double>(), 0.01);
  const Isometry3 calibrated = calib::pose_from_json(result["flange_from_scanner"], "tcp.json");
  EXPECT_LT(geometry::difference(calibrated, truth).translation_mm, 0.1);
  std::ifstream log(directory / "tool.log");
  const std::string message((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(message.find("estimated sphere radius"), std::string::npos) << message;
}

}  // namespace
}  // namespace scancell
