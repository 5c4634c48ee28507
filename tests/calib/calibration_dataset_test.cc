#include "calib/calibration_dataset.h"

#include <gtest/gtest.h>

namespace scancell::calib {
namespace {

TEST(CalibrationDataset, TcpRoundTripAndOptionalSigmas) {
  TcpDataset dataset;
  dataset.sphere_radius_mm = 15.38;
  dataset.sensor_sigma_mm = 0.012;
  const Isometry3 pose = geometry::make_isometry(geometry::Quaternion(0.5, 0.5, -0.5, 0.5), Vector3(1000.0, -20.5, 700.25));
  dataset.observations.push_back({pose, {Vector3(1, 2, 3), Vector3(-4.5, 0, 12)}});
  const TcpDataset parsed = parse_tcp_dataset(tcp_dataset_to_json(dataset));
  EXPECT_DOUBLE_EQ(parsed.sphere_radius_mm, 15.38);
  EXPECT_DOUBLE_EQ(*parsed.sensor_sigma_mm, 0.012);
  EXPECT_FALSE(parsed.robot_translation_sigma_mm.has_value());
  ASSERT_EQ(parsed.observations.size(), 1u);
  EXPECT_LT((parsed.observations[0].base_from_flange.matrix() - pose.matrix()).norm(), 1e-12);
  EXPECT_EQ(parsed.observations[0].points_scanner_mm[1], Vector3(-4.5, 0, 12));
}

TEST(CalibrationDataset, TurntableRoundTrip) {
  TurntableDataset dataset;
  dataset.sphere_radius_mm = 15.38;
  dataset.flange_from_scanner = geometry::make_isometry(geometry::Quaternion(0.0, 1.0, 0.0, 0.0), Vector3(527.2, 11.8, 420.6));
  dataset.observations.push_back({Isometry3::Identity(), {Vector3(1, 2, 3)}, geometry::radians_from_degrees(120.0), 1});
  const TurntableDataset parsed = parse_turntable_dataset(turntable_dataset_to_json(dataset));
  ASSERT_EQ(parsed.observations.size(), 1u);
  EXPECT_NEAR(parsed.observations[0].table_angle_rad, geometry::radians_from_degrees(120.0), 1e-12);
  EXPECT_EQ(parsed.observations[0].sphere, 1);
  EXPECT_LT((parsed.flange_from_scanner.matrix() - dataset.flange_from_scanner.matrix()).norm(), 1e-12);
}

void expect_error_mentioning(const std::string& json, const std::string& fragment) {
  try {
    parse_tcp_dataset(json);
    ADD_FAILURE() << "no error for " << json;
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find(fragment), std::string::npos) << error.what();
  }
}

TEST(CalibrationDataset, BadFilesNameTheBadElement) {
  expect_error_mentioning("{", "not valid JSON");
  expect_error_mentioning(R"({"observations": []})", "sphere_radius_mm");
  expect_error_mentioning(R"({"sphere_radius_mm": -2, "observations": []})", "must be > 0");
  expect_error_mentioning(R"({"sphere_radius_mm": 15, "observations": [{"flange_pose":
      {"x":0,"y":0,"z":0,"qw":1,"qx":0,"qy":0,"qz":0}, "points": [[1,2]]}]})", "observations[0].points[0]");
  expect_error_mentioning(R"({"sphere_radius_mm": 15, "observations": [{"flange_pose":
      {"x":0,"y":0,"z":0,"qw":2,"qx":0,"qy":0,"qz":0}, "points": []}]})", "observations[0].flange_pose");
  EXPECT_THROW(parse_turntable_dataset(R"({"sphere_radius_mm": 15, "observations": []})"), std::runtime_error);
  EXPECT_THROW(read_tcp_dataset("/nonexistent/dataset.json"), std::runtime_error);
}

}  // namespace
}  // namespace scancell::calib
