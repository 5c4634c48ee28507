// Recordings on file: the tool's JSON and the daemon's JSON-lines format, stripe pixels triangulated through
// the scanner calibration (optics::triangulate), and the cell calibration files.
#include "scan/scan_recording.h"

#include <gtest/gtest.h>

#include <fstream>

#include "calib/dataset_json.h"
#include "optics/reference_scanner.h"
#include "support/temp_directory.h"

namespace scancell::scan {
namespace {

calib::ScannerCalibration reference_scanner() {
  calib::ScannerCalibration scanner;
  scanner.camera = std::make_unique<optics::OpenCvCameraModel>(optics::reference_opencv_camera());
  scanner.laser_plane = optics::reference_laser_plane();
  return scanner;
}

TEST(ScanRecording, DaemonJsonLinesWithStripePixelsAreTriangulated) {
  testing::TempDirectory directory;
  const auto scanner = reference_scanner();
  // Pixels along a stripe and the scanner-frame points they must give.
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Vector3> expected;
  for (double v = 300.0; v <= 700.0; v += 100.0) {
    const Eigen::Vector2d pixel(620.0, v);
    const auto point = optics::triangulate(*scanner.camera, scanner.laser_plane, pixel);
    ASSERT_TRUE(point.has_value());
    pixels.push_back(pixel);
    expected.push_back(*point);
  }
  nlohmann::json stripe = nlohmann::json::array();
  for (const auto& uv : pixels) stripe.push_back({uv.x(), uv.y()});
  const Isometry3 pose = geometry::make_isometry(geometry::Quaternion::Identity(), Vector3(1000.0, 0.0, 500.0));
  {
    std::ofstream out(directory / "scan-profiles.jsonl");
    out << nlohmann::json{{"format", "scancell.scan_recording"}, {"version", 1}}.dump() << "\n";
    out << nlohmann::json{{"profile", {{"time_s", 1.5}, {"table_angle_deg", 0.0}, {"stripe", stripe}}}}.dump() << "\n";
    nlohmann::json later = calib::pose_to_json(pose);
    later["time_s"] = 2.0;
    nlohmann::json earlier = calib::pose_to_json(pose);
    earlier["time_s"] = 1.0;
    out << nlohmann::json{{"pose", later}}.dump() << "\n" << nlohmann::json{{"pose", earlier}}.dump() << "\n";
  }
  ScanRecording recording = read_scan_recording((directory / "scan-profiles.jsonl").string());
  ASSERT_EQ(recording.profiles.size(), 1u);
  ASSERT_EQ(recording.pose_stream.size(), 2u);
  EXPECT_LT(recording.pose_stream[0].time_s, recording.pose_stream[1].time_s);  // sorted
  EXPECT_TRUE(recording_needs_triangulation(recording));
  EXPECT_EQ(triangulate_recording(scanner, &recording), 0u);
  ASSERT_EQ(recording.profiles[0].points_scanner_mm.size(), expected.size());
  for (std::size_t k = 0; k < expected.size(); ++k) {
    EXPECT_LT((recording.profiles[0].points_scanner_mm[k] - expected[k]).norm(), 1e-9);
  }
  // Through the chain: the pose comes from the stream at t = 1.5.
  CellCalibrationFiles calibration;
  ReconstructionOptions options;
  options.max_pose_gap_s = 2.0;  // the two samples are 1 s apart
  const auto report = reconstruct_recording(recording, calibration, options);
  ASSERT_EQ(report.profiles_used, 1u);
  EXPECT_LT((report.points_mm[0] - pose * expected[0]).norm(), 1e-9);
}

// The writer and the reader are one format: a continuous profile (no pose of its own) takes its pose from the
// recorded stream under whatever time offset reads it; a stop-and-go profile keeps the pose measured at its frame.
TEST(ScanRecording, WrittenRecordingsReadBackAndContinuousPosesFollowTheTimeOffset) {
  testing::TempDirectory directory;
  const auto path = directory.path() / "job-7-profiles.jsonl";
  const Isometry3 measured = geometry::make_isometry(geometry::Quaternion::Identity(), Vector3(900.0, 10.0, 400.0));
  {
    ScanRecordingWriter writer(path, {{"job_id", 7}});
    writer.add_profile(1.5, geometry::radians_from_degrees(120.0), {{620.0f, 100.25f}, {621.5f, 101.0f}}, std::nullopt);
    writer.add_profile(3.0, 0.0, {{10.0f, 20.0f}}, measured);
    // The stream: x grows 100 mm/s from t = 1 s.
    for (int k = 0; k <= 20; ++k) {
      const double t = 1.0 + 0.05 * k;
      writer.add_pose({t, geometry::make_isometry(geometry::Quaternion::Identity(),
                                                  Vector3(1000.0 + 100.0 * (t - 1.0), 0.0, 500.0))});
    }
    // A next pass hands over its window from before it began: the overlap is not written twice.
    for (int k = 15; k <= 20; ++k) writer.add_pose({1.0 + 0.05 * k, Isometry3::Identity()});
    writer.close();
  }
  std::ifstream file(path);
  std::string header;
  std::getline(file, header);
  EXPECT_EQ(nlohmann::json::parse(header)["version"], kScanRecordingVersion);
  EXPECT_EQ(nlohmann::json::parse(header)["job_id"], 7);

  const ScanRecording recording = read_scan_recording(path.string());
  ASSERT_EQ(recording.profiles.size(), 2u);
  ASSERT_EQ(recording.pose_stream.size(), 21u);
  EXPECT_NEAR(geometry::degrees_from_radians(recording.profiles[0].table_angle_rad), 120.0, 1e-12);
  ASSERT_EQ(recording.profiles[0].stripe_pixels.size(), 2u);
  EXPECT_EQ(recording.profiles[0].stripe_pixels[0], Eigen::Vector2d(620.0, 100.25));
  EXPECT_FALSE(recording.profiles[0].base_from_flange.has_value());
  ASSERT_TRUE(recording.profiles[1].base_from_flange.has_value());
  EXPECT_TRUE(recording.profiles[1].base_from_flange->isApprox(measured));

  CellCalibration calibration;
  calibration.camera_to_robot_time_offset_s = 0.0;
  const auto at_zero = flange_pose_of(recording.profiles[0], recording.pose_stream, calibration, 0.1);
  calibration.camera_to_robot_time_offset_s = 0.2;  // a recalibrated offset: the pose 0.2 s earlier
  const auto at_offset = flange_pose_of(recording.profiles[0], recording.pose_stream, calibration, 0.1);
  ASSERT_TRUE(at_zero && at_offset);
  EXPECT_NEAR(at_zero->translation().x(), 1050.0, 1e-9);
  EXPECT_NEAR(at_offset->translation().x(), 1030.0, 1e-9);
  // The measured pose does not move with the offset.
  EXPECT_TRUE(flange_pose_of(recording.profiles[1], recording.pose_stream, calibration, 0.1)->isApprox(measured));
}

// Version 1 files stored the looked-up pose on continuous profiles: with pose lines, the stream decides; an
// unknown version or another format is refused naming the line.
TEST(ScanRecording, VersionOneRecordingsTakeTheirPosesFromTheStreamAndUnknownVersionsAreRefused) {
  testing::TempDirectory directory;
  const Isometry3 stored = geometry::make_isometry(geometry::Quaternion::Identity(), Vector3(5.0, 5.0, 5.0));
  const auto write = [&](const std::string& name, const nlohmann::json& header) {
    std::ofstream out(directory.path() / name);
    out << header.dump() << "\n";
    out << nlohmann::json{{"profile",
                           {{"time_s", 1.5},
                            {"table_angle_deg", 0.0},
                            {"stripe", {{1.0, 2.0}}},
                            {"base_from_flange", calib::pose_to_json(stored)}}}}
               .dump()
        << "\n";
    nlohmann::json pose = calib::pose_to_json(stored);
    pose["time_s"] = 1.0;
    out << nlohmann::json{{"pose", pose}}.dump() << "\n";
    return (directory.path() / name).string();
  };
  // Cut short by an unclean stop: half a last line, no newline.
  {
    const auto path = write("cut.jsonl", {{"format", "scancell.scan_recording"}, {"version", 2}});
    std::ofstream(path, std::ios::app) << R"({"profile": {"time_s": 2.0, "table_an)";
    const auto cut = read_scan_recording(path);
    EXPECT_TRUE(cut.cut_short);
    EXPECT_EQ(cut.profiles.size(), 1u);
  }
  const auto version_1 =
      read_scan_recording(write("v1.jsonl", {{"format", "scancell.scan_recording"}, {"version", 1}}));
  EXPECT_FALSE(version_1.profiles[0].base_from_flange.has_value());
  const auto version_2 =
      read_scan_recording(write("v2.jsonl", {{"format", "scancell.scan_recording"}, {"version", 2}}));
  EXPECT_TRUE(version_2.profiles[0].base_from_flange.has_value());
  for (const auto& [name, header] : std::vector<std::pair<std::string, nlohmann::json>>{
           {"v9.jsonl", {{"format", "scancell.scan_recording"}, {"version", 9}}},
           {"other.jsonl", {{"format", "something.else"}, {"version", 1}}}}) {
    try {
      read_scan_recording(write(name, header));
      ADD_FAILURE() << name << " was read";
    } catch (const std::runtime_error& error) {
      EXPECT_NE(std::string(error.what()).find(name + ":1"), std::string::npos) << error.what();
    }
  }
}

TEST(ScanRecording, JsonRoundTripAndCalibrationFiles) {
  testing::TempDirectory directory;
  ScanRecording recording;
  recording.profiles.push_back(
      {0.25, geometry::radians_from_degrees(120.0), Isometry3::Identity(), {Vector3(1, 2, 3)}, {}});
  { std::ofstream(directory / "recording.json") << scan_recording_to_json(recording); }
  const auto read = read_scan_recording((directory / "recording.json").string());
  ASSERT_EQ(read.profiles.size(), 1u);
  EXPECT_NEAR(read.profiles[0].table_angle_rad, geometry::radians_from_degrees(120.0), 1e-12);
  EXPECT_TRUE(read.profiles[0].base_from_flange.has_value());
  // A turned table without base_from_table is refused; the files' keys combine in order.
  std::ofstream(directory / "tcp.json")
      << R"({"flange_from_scanner": {"x": 1, "y": 2, "z": 3, "qw": 1, "qx": 0, "qy": 0, "qz": 0}})";
  std::ofstream(directory / "table.json")
      << R"({"base_from_table": {"x": 0, "y": 0, "z": 0, "qw": 1, "qx": 0, "qy": 0, "qz": 0}, "camera_to_robot_time_offset_s": 0.004})";
  const auto tcp_only = read_cell_calibration({(directory / "tcp.json").string()});
  EXPECT_THROW(reconstruct_recording(read, tcp_only, {}), std::runtime_error);
  const auto both = read_cell_calibration({(directory / "tcp.json").string(), (directory / "table.json").string()});
  EXPECT_DOUBLE_EQ(both.calibration.camera_to_robot_time_offset_s, 0.004);
  EXPECT_EQ(reconstruct_recording(read, both, {}).points_mm.size(), 1u);
  EXPECT_THROW(read_cell_calibration({(directory / "table.json").string()}), std::runtime_error);
  EXPECT_THROW(parse_scan_recording(R"({"profiles": [{"time_s": 1}]})"), std::runtime_error);
}

}  // namespace
}  // namespace scancell::scan
