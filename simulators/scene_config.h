#pragma once
// The simulated cell's configuration: one JSON scene file (config/simulated-scene.json is the default for
// the demo and the tests). Every key has a default, so `{}` is the default scene; a key of the wrong type or
// a value out of range is refused with a message naming the key. Poses are
//   {"translation_mm": [x, y, z], "rotation": [[r00, r01, r02], [..], [..]]}   or
//   {"translation_mm": [x, y, z], "euler_zyx_deg": [rz, ry, rx]}               (ABB's OrientZYX)
// Every true parameter is here; the daemon must find them by calibration, and the ground truth file repeats
// them for the tests to score against.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "geometry/rigid_transform.h"
#include "optics/camera_model.h"
#include "optics/dlt_camera_model.h"
#include "optics/laser_plane.h"
#include "optics/opencv_camera_model.h"
#include "simulators/modbus_axis_server.h"
#include "simulators/scene_shapes.h"
#include "simulators/simulated_axis.h"
#include "simulators/simulated_robot.h"
#include "simulators/stripe_renderer.h"

namespace scancell::simulators {

using Json = nlohmann::json;

struct CameraConfig {
  std::string model = "dlt";  // "dlt" (the paper's) or "opencv"
  optics::PinholeIntrinsics intrinsics;
  optics::DltDistortion dlt_distortion;
  optics::OpenCvDistortion opencv_distortion;
  geometry::Isometry3 camera_from_scanner = geometry::Isometry3::Identity();
  optics::ImageSize image_size{1280, 1024};
  std::string serial = "SIM01";
  std::string interface_address = "127.0.0.1";  // where the GigE Vision camera answers
  // Camera tick clock: camera time = offset + (1 + drift) · world time (no PTP).
  double clock_offset_s = 1000.0;
  double clock_drift_ppm = -40.0;
  std::unique_ptr<optics::CameraModel> make_model() const;
};

struct TurntableConfig {
  AxisOptions axis;
  // Motor revolutions per table revolution, and the sign between motor pulses and table angle.
  double gear_ratio = 90.0;
  int direction = 1;
  // The table frame at motor position 0: origin on the true axis, z along it (a slightly tilted axis).
  geometry::Isometry3 base_from_table = geometry::Isometry3::Identity();
  // A once-per-turn angle error of the gear (eccentricity): true = nominal + a sin(nominal + φ).
  double angle_error_amplitude_deg = 0.0;
  double angle_error_phase_deg = 0.0;
  std::uint16_t port = 1502;
};

struct StageConfig {
  AxisOptions axis;
  // Carriage travel per motor revolution.
  double lead_mm_per_rev = 2.0;
  int direction = 1;
  // The carriage frame at motor position 0; it moves along its own +z.
  geometry::Isometry3 base_from_stage = geometry::Isometry3::Identity();
  std::uint16_t port = 1503;
};

enum class ObjectFrame { kBase, kTable, kStage };

struct ObjectConfig {
  std::string name;
  std::string kind;  // sphere, plane, hole_block, freeform, mesh
  ObjectFrame frame = ObjectFrame::kBase;
  geometry::Isometry3 parent_from_object = geometry::Isometry3::Identity();
  double reflectance = 1.0;
  double radius_mm = 0.0;  // sphere; plane (disc) when > 0
  double half_x_mm = 0.0;  // plane (rectangle)
  double half_y_mm = 0.0;
  HoleGrid grid;            // hole_block
  FreeformSurface surface;  // freeform
  std::string mesh_file;    // mesh: an STL or PLY file (relative paths are relative to the scene file)
  std::string group;        // e.g. "ball_bar", "two_sphere_fixture"
};

struct FaultEvent {
  double at_s = 0.0;   // world time
  std::string device;  // robot, turntable, stage, camera
  std::string kind;    // see faults.h
  Json parameters = Json::object();
};

struct SceneConfig {
  double time_scale = 1.0;
  std::uint64_t seed = 1;
  RobotOptions robot;
  std::uint16_t abb_command_port = 5000;
  std::uint16_t abb_stream_port = 5001;
  geometry::Isometry3 flange_from_scanner = geometry::Isometry3::Identity();
  CameraConfig camera;
  optics::LaserPlane laser_plane;
  // Where the laser fan starts (scanner frame, projected onto the plane); default: beside the camera.
  std::optional<Eigen::Vector3d> laser_origin_mm;
  StripeOptions stripe;
  TurntableConfig turntable;
  StageConfig stage;
  std::vector<ObjectConfig> objects;
  std::vector<FaultEvent> faults;

  // The default scene (what `{}` gives).
  SceneConfig();
  // Throws std::invalid_argument naming the key.
  static SceneConfig from_json(const Json& json);
  static SceneConfig load(const std::filesystem::path& path);
  Eigen::Vector3d laser_origin() const;
};

Json json_from_pose(const geometry::Isometry3& pose);
geometry::Isometry3 pose_from_json(const Json& json, const std::string& key);

}  // namespace scancell::simulators
