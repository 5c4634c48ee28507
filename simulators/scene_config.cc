#include "simulators/scene_config.h"

#include <array>
#include <cmath>
#include <fstream>
#include <limits>
#include <stdexcept>

#include "base/bounded_json.h"
#include "base/settings_reader.h"
#include "geometry/abb_pose.h"
#include "optics/reference_scanner.h"

namespace scancell::simulators {

using geometry::Isometry3;
using geometry::Matrix3;
using geometry::Vector3;

namespace {

// The scene file is read with the common settings reader's value readers (base/settings_reader.h), so its
// refusals have the shape of every other settings file: "turntable.gear_ratio: must be > 0".
[[noreturn]] void fail(const std::string& key, const std::string& problem) { throw base::SettingsError(key, problem); }

constexpr base::NumberRange kAnyFinite{std::numeric_limits<double>::lowest(), std::numeric_limits<double>::max()};

double number(const Json& object, const std::string& name, const std::string& key, double fallback) {
  if (!object.contains(name)) return fallback;
  return base::read_number(object.at(name), base::json_path(key, name), kAnyFinite);
}

bool boolean(const Json& object, const std::string& name, const std::string& key, bool fallback) {
  if (!object.contains(name)) return fallback;
  if (!object.at(name).is_boolean()) fail(base::json_path(key, name), "must be true or false");
  return object.at(name).get<bool>();
}

std::string text(const Json& object, const std::string& name, const std::string& key, const std::string& fallback) {
  if (!object.contains(name)) return fallback;
  return base::read_text(object.at(name), base::json_path(key, name));
}

// Runs an options struct's Check() and reports its complaint under the scene key.
template <typename Checkable>
void check_under(const std::string& key, const Checkable& checkable) {
  try {
    checkable.Check();
  } catch (const std::invalid_argument& error) {
    fail(key, error.what());
  }
}

std::uint16_t port(const Json& object, const std::string& name, const std::string& key, std::uint16_t fallback) {
  if (!object.contains(name)) return fallback;
  return static_cast<std::uint16_t>(base::read_integer(object.at(name), base::json_path(key, name), {0, 65535}));
}

Vector3 vector3(const Json& value, const std::string& key) {
  const std::array<double, 3> v = base::read_vector3(value, key);
  return {v[0], v[1], v[2]};
}

const Json& section(const Json& json, const std::string& name, const std::string& key) {
  static const Json empty = Json::object();
  if (!json.contains(name)) return empty;
  if (!json.at(name).is_object()) fail(base::json_path(key, name), "must be an object");
  return json.at(name);
}

void parse_axis(const Json& json, const std::string& key, AxisOptions& axis) {
  axis.pulses_per_revolution =
      static_cast<std::uint32_t>(number(json, "pulses_per_revolution", key, axis.pulses_per_revolution));
  axis.max_rpm = number(json, "max_rpm", key, axis.max_rpm);
  axis.home_switch_pulses = number(json, "home_switch_pulses", key, axis.home_switch_pulses);
  axis.homing_rpm = number(json, "homing_rpm", key, axis.homing_rpm);
  axis.quick_stop_ms_per_1000rpm = number(json, "quick_stop_ms_per_1000rpm", key, axis.quick_stop_ms_per_1000rpm);
  axis.homed_at_power_on = boolean(json, "homed_at_power_on", key, axis.homed_at_power_on);
  axis.alarm_clears_homed = boolean(json, "alarm_clears_homed", key, axis.alarm_clears_homed);
  axis.start_latency_s = number(json, "start_latency_ms", key, axis.start_latency_s * 1e3) * 1e-3;
  check_under(key, axis);
}

ObjectConfig sphere(const std::string& name, ObjectFrame frame, const Vector3& centre, double radius,
                    const std::string& group = {}) {
  ObjectConfig object;
  object.name = name;
  object.kind = "sphere";
  object.frame = frame;
  object.parent_from_object.translation() = centre;
  object.radius_mm = radius;
  object.group = group;
  return object;
}

ObjectConfig parse_object(const Json& json, const std::string& key) {
  if (!json.is_object()) fail(key, "must be an object");
  ObjectConfig object;
  object.name = text(json, "name", key, "");
  if (object.name.empty()) fail(key + ".name", "is required");
  object.kind = text(json, "kind", key, "");
  const std::string frame = text(json, "frame", key, "base");
  if (frame == "base")
    object.frame = ObjectFrame::kBase;
  else if (frame == "table")
    object.frame = ObjectFrame::kTable;
  else if (frame == "stage")
    object.frame = ObjectFrame::kStage;
  else
    fail(key + ".frame", "must be base, table or stage");
  if (json.contains("pose")) object.parent_from_object = pose_from_json(json.at("pose"), key + ".pose");
  if (json.contains("centre_mm"))
    object.parent_from_object.translation() = vector3(json.at("centre_mm"), key + ".centre_mm");
  object.reflectance = number(json, "reflectance", key, 1.0);
  object.group = text(json, "group", key, "");
  if (object.reflectance < 0 || object.reflectance > 1) fail(key + ".reflectance", "must be in 0..1");
  if (object.kind == "sphere") {
    object.radius_mm = number(json, "radius_mm", key, 0.0);
    if (!(object.radius_mm > 0)) fail(key + ".radius_mm", "must be > 0");
  } else if (object.kind == "plane") {
    object.radius_mm = number(json, "radius_mm", key, 0.0);
    object.half_x_mm = number(json, "half_x_mm", key, 0.0);
    object.half_y_mm = number(json, "half_y_mm", key, 0.0);
    if (!(object.radius_mm > 0) && !(object.half_x_mm > 0 && object.half_y_mm > 0)) {
      fail(key, "a plane needs radius_mm > 0 or half_x_mm and half_y_mm > 0");
    }
  } else if (object.kind == "hole_block") {
    object.grid.rows = static_cast<int>(number(json, "rows", key, object.grid.rows));
    object.grid.columns = static_cast<int>(number(json, "columns", key, object.grid.columns));
    object.grid.pitch_mm = number(json, "pitch_mm", key, object.grid.pitch_mm);
    object.grid.hole_radius_mm = number(json, "hole_radius_mm", key, object.grid.hole_radius_mm);
    object.grid.margin_mm = number(json, "margin_mm", key, object.grid.margin_mm);
    check_under(key, object.grid);
  } else if (object.kind == "freeform") {
    object.surface.half_x_mm = number(json, "half_x_mm", key, object.surface.half_x_mm);
    object.surface.half_y_mm = number(json, "half_y_mm", key, object.surface.half_y_mm);
    object.surface.wave_amplitude_mm = number(json, "wave_amplitude_mm", key, 0.0);
    object.surface.wave_length_mm = number(json, "wave_length_mm", key, object.surface.wave_length_mm);
    object.surface.wave_phase_rad = geometry::radians_from_degrees(number(json, "wave_phase_deg", key, 0.0));
    if (json.contains("bumps")) {
      if (!json.at("bumps").is_array()) fail(key + ".bumps", "must be an array");
      for (std::size_t i = 0; i < json.at("bumps").size(); ++i) {
        const Json& bump = json.at("bumps")[i];
        const std::string bump_key = key + ".bumps[" + std::to_string(i) + "]";
        object.surface.bumps.push_back({number(bump, "amplitude_mm", bump_key, 0.0),
                                        number(bump, "x_mm", bump_key, 0.0), number(bump, "y_mm", bump_key, 0.0),
                                        number(bump, "sigma_mm", bump_key, 1.0)});
      }
    }
    check_under(key, object.surface);
  } else if (object.kind == "mesh") {
    object.mesh_file = text(json, "file", key, "");
    if (object.mesh_file.empty()) fail(key + ".file", "is required for a mesh (an .stl or .ply file)");
  } else {
    fail(key + ".kind", "must be sphere, plane, hole_block, freeform or mesh (got '" + object.kind + "')");
  }
  return object;
}

}  // namespace

Json json_from_pose(const Isometry3& pose) {
  const Matrix3 r = pose.linear();
  const Vector3 t = pose.translation();
  return Json{{"translation_mm", {t.x(), t.y(), t.z()}},
              {"rotation", {{r(0, 0), r(0, 1), r(0, 2)}, {r(1, 0), r(1, 1), r(1, 2)}, {r(2, 0), r(2, 1), r(2, 2)}}}};
}

Isometry3 pose_from_json(const Json& json, const std::string& key) {
  if (!json.is_object()) fail(key, "must be an object with translation_mm and rotation or euler_zyx_deg");
  Isometry3 pose = Isometry3::Identity();
  if (json.contains("translation_mm")) pose.translation() = vector3(json.at("translation_mm"), key + ".translation_mm");
  if (json.contains("rotation")) {
    const Json& rows = json.at("rotation");
    if (!rows.is_array() || rows.size() != 3) fail(key + ".rotation", "must be 3 rows of 3 numbers");
    Matrix3 rotation;
    for (int i = 0; i < 3; ++i) rotation.row(i) = vector3(rows[i], key + ".rotation").transpose();
    if (rotation.determinant() <= 0) fail(key + ".rotation", "is not a rotation (det <= 0: a left-handed frame)");
    // Printed matrices (the paper's) are orthonormal only to 4 digits: take the nearest rotation.
    const Matrix3 nearest = geometry::nearest_rotation(rotation);
    if ((nearest - rotation).cwiseAbs().maxCoeff() > 1e-2) fail(key + ".rotation", "is not close to a rotation");
    pose.linear() = nearest;
  } else if (json.contains("euler_zyx_deg")) {
    const Vector3 angles = vector3(json.at("euler_zyx_deg"), key + ".euler_zyx_deg");
    pose.linear() = geometry::rotation_from_euler_zyx(geometry::radians_from_degrees(angles[0]),
                                                      geometry::radians_from_degrees(angles[1]),
                                                      geometry::radians_from_degrees(angles[2]));
  }
  return pose;
}

std::unique_ptr<optics::CameraModel> CameraConfig::make_model() const {
  if (model == "dlt")
    return std::make_unique<optics::DltCameraModel>(intrinsics, dlt_distortion, camera_from_scanner, image_size);
  return std::make_unique<optics::OpenCvCameraModel>(intrinsics, opencv_distortion, camera_from_scanner, image_size);
}

SceneConfig::SceneConfig() {
  // The paper's scanner TCP (section 4.2), orthonormalised.
  Matrix3 rotation;
  rotation << -0.0070, -0.9998, 0.0030,  //
      0.1476, -0.0040, -0.9890,          //
      0.9890, -0.0064, 0.1477;
  flange_from_scanner =
      geometry::make_isometry(geometry::nearest_rotation(rotation), Vector3(527.215, 11.762, 420.643));
  camera.intrinsics = optics::reference_intrinsics();
  camera.dlt_distortion = optics::reference_dlt_distortion();
  camera.opencv_distortion = optics::reference_opencv_distortion();
  camera.camera_from_scanner = optics::reference_camera_from_scanner();
  camera.image_size = optics::reference_image_size();
  laser_plane = optics::reference_laser_plane();
  robot.seed = seed;

  // Turntable: 10000 pulses per motor turn behind a 90:1 worm gear; its axis tilted by 0.3°.
  turntable.axis.name = "turntable";
  turntable.axis.pulses_per_revolution = 10000;
  turntable.base_from_table = geometry::make_isometry(
      Matrix3(Eigen::AngleAxisd(geometry::radians_from_degrees(0.3), Vector3(1, 1, 0).normalized())),
      Vector3(1400.0, 800.0, 400.0));
  turntable.angle_error_amplitude_deg = 0.004;
  turntable.angle_error_phase_deg = 30.0;
  // Stage: a 2 mm lead screw, the carriage's +z up, the block face looking up at the scanner.
  stage.axis.name = "stage";
  stage.axis.pulses_per_revolution = 10000;
  stage.base_from_stage = geometry::make_isometry(Matrix3::Identity(), Vector3(1100.0, -700.0, 300.0));

  // Objects: a fixed sphere; a ball bar; on the table the table top, a two-sphere fixture, one more sphere
  // and the large mould; on the stage the hole block.
  // The fixed sphere (TCP calibration) on a pedestal where the scanner reaches it over a wide range of yaws.
  objects.push_back(sphere("fixed_sphere", ObjectFrame::kBase, Vector3(1100.0, -300.0, 1300.0), 15.38));
  objects.push_back(sphere("ball_bar_a", ObjectFrame::kBase, Vector3(1150.0, 250.0, 600.0), 12.7, "ball_bar"));
  objects.push_back(sphere("ball_bar_b", ObjectFrame::kBase, Vector3(1390.0, 250.0, 780.0), 12.7, "ball_bar"));
  ObjectConfig table_top;
  table_top.name = "table_top";
  table_top.kind = "plane";
  table_top.frame = ObjectFrame::kTable;
  table_top.radius_mm = 400.0;
  table_top.reflectance = 0.5;
  objects.push_back(table_top);
  objects.push_back(sphere("fixture_low", ObjectFrame::kTable, Vector3(250.0, 0.0, 80.0), 15.38, "two_sphere_fixture"));
  objects.push_back(
      sphere("fixture_high", ObjectFrame::kTable, Vector3(250.0, 0.0, 180.0), 15.38, "two_sphere_fixture"));
  objects.push_back(sphere("table_sphere", ObjectFrame::kTable, Vector3(-200.0, 200.0, 60.0), 15.38));
  ObjectConfig mould;
  mould.name = "mould";
  mould.kind = "freeform";
  mould.frame = ObjectFrame::kTable;
  mould.parent_from_object.translation() = Vector3(0.0, -150.0, 120.0);
  mould.surface.half_x_mm = 750.0;
  mould.surface.half_y_mm = 150.0;
  mould.surface.bumps = {{40.0, -400.0, 20.0, 120.0}, {-25.0, 150.0, -40.0, 90.0}, {30.0, 500.0, 30.0, 110.0}};
  mould.surface.wave_amplitude_mm = 8.0;
  mould.surface.wave_length_mm = 600.0;
  mould.reflectance = 0.8;
  objects.push_back(mould);
  ObjectConfig block;
  block.name = "hole_block";
  block.kind = "hole_block";
  block.frame = ObjectFrame::kStage;
  objects.push_back(block);
}

Eigen::Vector3d SceneConfig::laser_origin() const {
  if (laser_origin_mm) return *laser_origin_mm;
  // Beside the camera, on the plane, at the camera's height (the scanner's baseline).
  const Eigen::Isometry3d scanner_from_camera = camera.camera_from_scanner.inverse();
  const Vector3 centre = scanner_from_camera.translation();
  const Vector3 n = laser_plane.normal;
  return Vector3(-(laser_plane.offset_mm + n.y() * centre.y() + n.z() * centre.z()) / n.x(), centre.y(), centre.z());
}

SceneConfig SceneConfig::from_json(const Json& json) {
  if (!json.is_object()) fail("scene", "must be a JSON object");
  SceneConfig scene;
  scene.time_scale = number(json, "time_scale", "", scene.time_scale);
  if (!(scene.time_scale > 0 && scene.time_scale <= 1000)) fail("time_scale", "must be in (0, 1000]");
  scene.seed = static_cast<std::uint64_t>(number(json, "seed", "", 1));
  scene.robot.seed = scene.seed;
  scene.stripe.seed = scene.seed + 1;

  const Json& robot = section(json, "robot", "");
  RobotOptions& r = scene.robot;
  r.serial = text(robot, "serial", "robot", r.serial);
  r.max_speed_mm_s = number(robot, "max_speed_mm_s", "robot", r.max_speed_mm_s);
  r.acceleration_mm_s2 = number(robot, "acceleration_mm_s2", "robot", r.acceleration_mm_s2);
  r.repeatability_mm = number(robot, "repeatability_mm", "robot", r.repeatability_mm);
  r.repeatability_deg = number(robot, "repeatability_deg", "robot", r.repeatability_deg);
  r.clock_offset_s = number(robot, "clock_offset_s", "robot", r.clock_offset_s);
  r.clock_drift_ppm = number(robot, "clock_drift_ppm", "robot", r.clock_drift_ppm);
  r.kinematic_error = boolean(robot, "kinematic_error", "robot", r.kinematic_error);
  if (robot.contains("dh_error")) {
    const Json& rows = robot.at("dh_error");
    if (!rows.is_array() || rows.size() != 6)
      fail("robot.dh_error", "must be 6 rows of [Δd_mm, Δa_mm, Δα_deg, Δθ_deg]");
    for (int i = 0; i < 6; ++i) {
      if (!rows[i].is_array() || rows[i].size() != 4) fail("robot.dh_error", "must be 6 rows of 4 numbers");
      for (int j = 0; j < 4; ++j) {
        r.dh_error[i][j] = base::read_number(rows[i][j], "robot.dh_error[" + std::to_string(i) + "]", kAnyFinite);
      }
    }
  }
  if (robot.contains("home_joints_deg")) {
    const Json& joints = robot.at("home_joints_deg");
    if (!joints.is_array() || joints.size() != 6) fail("robot.home_joints_deg", "must be 6 numbers");
    for (int i = 0; i < 6; ++i)
      r.home_joints_deg[i] = base::read_number(joints[i], "robot.home_joints_deg", kAnyFinite, "°");
  }
  check_under("robot", r);
  scene.abb_command_port = port(robot, "command_port", "robot", scene.abb_command_port);
  scene.abb_stream_port = port(robot, "stream_port", "robot", scene.abb_stream_port);

  const Json& scanner = section(json, "scanner", "");
  if (scanner.contains("flange_from_scanner")) {
    scene.flange_from_scanner = pose_from_json(scanner.at("flange_from_scanner"), "scanner.flange_from_scanner");
  }
  if (scanner.contains("laser_plane")) {
    const Json& plane = scanner.at("laser_plane");
    if (!plane.is_array() || plane.size() != 4) fail("scanner.laser_plane", "must be [a, b, c, d]");
    const std::string key = "scanner.laser_plane";
    std::array<double, 4> abcd{};
    for (int i = 0; i < 4; ++i) abcd[i] = base::read_number(plane[i], key, kAnyFinite);
    try {
      scene.laser_plane = optics::LaserPlane::from_coefficients(abcd[0], abcd[1], abcd[2], abcd[3]);
    } catch (const std::exception& error) {
      fail("scanner.laser_plane", error.what());
    }
  }
  if (scanner.contains("laser_origin_mm"))
    scene.laser_origin_mm = vector3(scanner.at("laser_origin_mm"), "scanner.laser_origin_mm");
  const Json& camera = section(scanner, "camera", "scanner");
  CameraConfig& c = scene.camera;
  c.model = text(camera, "model", "scanner.camera", c.model);
  if (c.model != "dlt" && c.model != "opencv") fail("scanner.camera.model", "must be dlt or opencv");
  c.serial = text(camera, "serial", "scanner.camera", c.serial);
  c.interface_address = text(camera, "address", "scanner.camera", c.interface_address);
  c.intrinsics.fx_px = number(camera, "fx_px", "scanner.camera", c.intrinsics.fx_px);
  c.intrinsics.fy_px = number(camera, "fy_px", "scanner.camera", c.intrinsics.fy_px);
  c.intrinsics.cx_px = number(camera, "cx_px", "scanner.camera", c.intrinsics.cx_px);
  c.intrinsics.cy_px = number(camera, "cy_px", "scanner.camera", c.intrinsics.cy_px);
  c.image_size.width_px = static_cast<int>(number(camera, "width_px", "scanner.camera", c.image_size.width_px));
  c.image_size.height_px = static_cast<int>(number(camera, "height_px", "scanner.camera", c.image_size.height_px));
  if (c.image_size.width_px < 16 || c.image_size.height_px < 16 || c.image_size.width_px > 8192 ||
      c.image_size.height_px > 8192) {
    fail("scanner.camera", "width_px and height_px must be in 16..8192");
  }
  c.clock_offset_s = number(camera, "clock_offset_s", "scanner.camera", c.clock_offset_s);
  c.clock_drift_ppm = number(camera, "clock_drift_ppm", "scanner.camera", c.clock_drift_ppm);
  if (camera.contains("distortion")) {
    const Json& d = camera.at("distortion");
    const std::string key = "scanner.camera.distortion";
    c.dlt_distortion = {number(d, "k1", key, 0), number(d, "k2", key, 0), number(d, "k3", key, 0),
                        number(d, "p1", key, 0), number(d, "p2", key, 0)};
    c.opencv_distortion = {number(d, "k1", key, 0), number(d, "k2", key, 0), number(d, "p1", key, 0),
                           number(d, "p2", key, 0), number(d, "k3", key, 0)};
  }
  if (camera.contains("camera_from_scanner")) {
    c.camera_from_scanner = pose_from_json(camera.at("camera_from_scanner"), "scanner.camera.camera_from_scanner");
  }
  try {
    (void)c.make_model();  // the camera model checks intrinsics and camera_from_scanner
  } catch (const std::invalid_argument& error) {
    fail("scanner.camera", error.what());
  }
  const Json& stripe = section(scanner, "stripe", "scanner");
  StripeOptions& s = scene.stripe;
  s.stripe_sigma_px = number(stripe, "sigma_px", "scanner.stripe", s.stripe_sigma_px);
  s.peak_dn = number(stripe, "peak_dn", "scanner.stripe", s.peak_dn);
  s.illumination_dn = number(stripe, "illumination_dn", "scanner.stripe", s.illumination_dn);
  s.speckle_contrast = number(stripe, "speckle_contrast", "scanner.stripe", s.speckle_contrast);
  s.shot_noise_dn = number(stripe, "shot_noise_dn", "scanner.stripe", s.shot_noise_dn);
  s.read_noise_dn = number(stripe, "read_noise_dn", "scanner.stripe", s.read_noise_dn);
  s.dark_level_dn = number(stripe, "dark_level_dn", "scanner.stripe", s.dark_level_dn);
  s.fan_half_angle_deg = number(stripe, "fan_half_angle_deg", "scanner.stripe", s.fan_half_angle_deg);
  check_under("scanner.stripe", s);

  const Json& table = section(json, "turntable", "");
  parse_axis(table, "turntable", scene.turntable.axis);
  scene.turntable.gear_ratio = number(table, "gear_ratio", "turntable", scene.turntable.gear_ratio);
  if (!(scene.turntable.gear_ratio > 0)) fail("turntable.gear_ratio", "must be > 0");
  scene.turntable.direction = static_cast<int>(number(table, "direction", "turntable", scene.turntable.direction));
  if (scene.turntable.direction != 1 && scene.turntable.direction != -1) fail("turntable.direction", "must be 1 or -1");
  if (table.contains("base_from_table"))
    scene.turntable.base_from_table = pose_from_json(table.at("base_from_table"), "turntable.base_from_table");
  scene.turntable.angle_error_amplitude_deg =
      number(table, "angle_error_amplitude_deg", "turntable", scene.turntable.angle_error_amplitude_deg);
  scene.turntable.angle_error_phase_deg =
      number(table, "angle_error_phase_deg", "turntable", scene.turntable.angle_error_phase_deg);
  scene.turntable.port = port(table, "port", "turntable", scene.turntable.port);

  const Json& stage = section(json, "stage", "");
  parse_axis(stage, "stage", scene.stage.axis);
  scene.stage.lead_mm_per_rev = number(stage, "lead_mm_per_rev", "stage", scene.stage.lead_mm_per_rev);
  if (!(scene.stage.lead_mm_per_rev > 0)) fail("stage.lead_mm_per_rev", "must be > 0");
  scene.stage.direction = static_cast<int>(number(stage, "direction", "stage", scene.stage.direction));
  if (scene.stage.direction != 1 && scene.stage.direction != -1) fail("stage.direction", "must be 1 or -1");
  if (stage.contains("base_from_stage"))
    scene.stage.base_from_stage = pose_from_json(stage.at("base_from_stage"), "stage.base_from_stage");
  scene.stage.port = port(stage, "port", "stage", scene.stage.port);

  if (json.contains("objects")) {
    if (!json.at("objects").is_array()) fail("objects", "must be an array");
    scene.objects.clear();
    for (std::size_t i = 0; i < json.at("objects").size(); ++i) {
      scene.objects.push_back(parse_object(json.at("objects")[i], "objects[" + std::to_string(i) + "]"));
    }
  }
  if (json.contains("faults")) {
    if (!json.at("faults").is_array()) fail("faults", "must be an array");
    for (std::size_t i = 0; i < json.at("faults").size(); ++i) {
      const Json& entry = json.at("faults")[i];
      const std::string key = "faults[" + std::to_string(i) + "]";
      if (!entry.is_object()) fail(key, "must be an object");
      FaultEvent event;
      event.at_s = number(entry, "at_s", key, 0.0);
      event.device = text(entry, "device", key, "");
      event.kind = text(entry, "kind", key, "");
      if (event.device.empty() || event.kind.empty()) fail(key, "needs device and kind");
      event.parameters = entry;
      scene.faults.push_back(event);
    }
  }
  return scene;
}

SceneConfig SceneConfig::load(const std::filesystem::path& path) {
  SceneConfig scene;
  try {
    scene = from_json(base::read_json_file(path.string(), base::kApiJsonLimits));
  } catch (const std::exception& error) {  // a missing file, too large, not JSON, or a refused value
    throw std::invalid_argument("scene " + path.string() + ": " + error.what());
  }
  for (ObjectConfig& object : scene.objects) {
    if (object.kind == "mesh" && std::filesystem::path(object.mesh_file).is_relative()) {
      object.mesh_file = (path.parent_path() / object.mesh_file).string();
    }
  }
  return scene;
}

}  // namespace scancell::simulators
