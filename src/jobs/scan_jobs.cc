#include "jobs/scan_jobs.h"

#include <zlib.h>

#include <cstdio>
#include <fstream>
#include <thread>

#include <spdlog/spdlog.h>

#include "calib/dataset_json.h"
#include "calib/sphere_pose_planner.h"
#include "drivers/device_error.h"
#include "jobs/calibration_jobs.h"
#include "jobs/job_pictures.h"
#include "scan/profile_pipeline.h"
#include "scan/scan_planner.h"
#include "scan/streaming_ply_writer.h"
#include "scan/validation.h"

namespace scancell::jobs {
namespace {

using Json = nlohmann::json;
using namespace std::chrono_literals;

// The highest frame rate a continuous scan may ask of the camera (GigE Vision line-scan rates are higher,
// but the pipeline's sustained rate is the limit; see bench/RESULTS.md).
constexpr double kMaxFrameRateHz = 1000.0;

Json vector_json(const Vector3& v) { return Json::array({v.x(), v.y(), v.z()}); }

std::string crc32_of_file(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::vector<char> buffer(1 << 20);
  uLong crc = ::crc32(0L, Z_NULL, 0);
  while (file) {
    file.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    crc = ::crc32(crc, reinterpret_cast<const Bytef*>(buffer.data()), static_cast<uInt>(file.gcount()));
  }
  char text[9];
  std::snprintf(text, sizeof text, "%08lx", static_cast<unsigned long>(crc));
  return text;
}

scan::CellCalibration cell_calibration(const CalibrationsInUse& in_use) {
  scan::CellCalibration calibration;
  calibration.flange_from_scanner = *in_use.flange_from_scanner;
  if (in_use.base_from_table) calibration.base_from_table = *in_use.base_from_table;
  calibration.camera_to_robot_time_offset_s = in_use.camera_to_robot_time_offset_s;
  return calibration;
}

// A cloud being written for a job: its record (incomplete until finish), its PLY and its recording.
class CloudOutput {
 public:
  CloudOutput(store::CellStore& store, std::int64_t job_id, scan::OutputFrame frame, const Json& recording_header)
      : store_(store) {
    const std::string name = "job-" + std::to_string(job_id);
    relative_path_ = "clouds/" + name + ".ply";
    writer_ = std::make_unique<scan::StreamingPlyWriter>((store.state_directory() / relative_path_).string());
    store::CloudRecord record;
    record.job_id = job_id;
    record.path = relative_path_;
    record.format = "ply";
    record.frame = scan::to_string(frame);
    cloud_id_ = store.add_cloud(record);
    recording_path_ = "recordings/" + name + "-profiles.jsonl";
    recording_.open(store.state_directory() / recording_path_);
    if (!recording_) throw std::runtime_error("cannot write " + (store.state_directory() / recording_path_).string());
    recording_ << recording_header.dump() << '\n';
  }

  void add(const scan::ProcessedProfile& profile) {
    writer_->add(profile.points_out_mm);
    Json stripe = Json::array();
    for (const auto& pixel : profile.stripe_pixels) stripe.push_back({pixel.x(), pixel.y()});
    Json line = {{"time_s", profile.mid_exposure_time_s},
                 {"table_angle_deg", geometry::degrees_from_radians(profile.table_angle_rad)},
                 {"stripe", std::move(stripe)}};
    if (profile.base_from_flange) line["base_from_flange"] = calib::pose_to_json(*profile.base_from_flange);
    recording_ << Json{{"profile", line}}.dump() << '\n';
    // Keep the record's count close to the file's, so an interrupted job shows what it has.
    if (++profiles_ % 200 == 0) {
      writer_->flush();
      recording_.flush();
      store_.update_cloud(cloud_id_, writer_->point_count(), 0, false);
    }
  }

  void add_pose_samples(const std::vector<drivers::RobotSample>& samples) {
    for (const auto& sample : samples) {
      Json pose = calib::pose_to_json(sample.base_from_flange);
      pose["time_s"] = sample.time_s;
      recording_ << Json{{"pose", pose}}.dump() << '\n';
    }
    recording_.flush();
  }

  Json finish() {
    const std::int64_t size = writer_->finish();
    recording_.close();
    const std::string crc = crc32_of_file(store_.state_directory() / relative_path_);
    store_.update_cloud(cloud_id_, writer_->point_count(), size, true, crc);
    return {{"cloud_id", cloud_id_}, {"points", writer_->point_count()}, {"path", relative_path_},
            {"recording", recording_path_}, {"crc32", crc}};
  }

  std::int64_t cloud_id() const { return cloud_id_; }

 private:
  store::CellStore& store_;
  std::string relative_path_, recording_path_;
  std::unique_ptr<scan::StreamingPlyWriter> writer_;
  std::ofstream recording_;
  std::int64_t cloud_id_ = 0;
  std::uint64_t profiles_ = 0;
};

struct PassPlan {
  std::vector<scan::ScanPass> passes;
  double kept_length_fraction = 1.0;
  std::vector<std::string> notes;
};

// ---------------------------------------------------------------------------------------------------------
class ScanJob final : public JobKind {
 public:
  ScanJob(CellContext cell, store::CellStore& store) : cell_(cell), store_(store) {}
  std::string name() const override { return "scan"; }
  bool uses_hardware() const override { return true; }

  void validate(const Json& request) const override {
    check_request_keys(request, {"mode", "frame", "passes", "box", "table_angles_deg", "overlap", "speed_mm_s",
                                 "step_mm", "run_in_mm", "scanner_yaw_deg", "profile_spacing_mm", "label"});
    const std::string mode = request.value("mode", "continuous");
    if (mode != "continuous" && mode != "stop_and_go") throw InvalidJob("'mode' must be continuous or stop_and_go");
    try {
      scan::output_frame_from_string(request.value("frame", "base"));
    } catch (const std::exception&) {
      throw InvalidJob("'frame' must be base or table");
    }
    for (const char* key : {"step_mm", "profile_spacing_mm"}) {
      if (request.contains(key) && !(request[key].is_number() && request[key].get<double>() > 0)) {
        throw InvalidJob(std::string("'") + key + "' must be a positive number");
      }
    }
    if (request.contains("profile_spacing_mm")) {
      const double rate_hz = request.value("speed_mm_s", 20.0) / request["profile_spacing_mm"].get<double>();
      if (rate_hz > kMaxFrameRateHz) {
        throw InvalidJob("'profile_spacing_mm' asks " + std::to_string(rate_hz) + " frames/s at this speed; at most " +
                         std::to_string(kMaxFrameRateHz) + " (slow down or space the profiles further)");
      }
    }
    const PassPlan plan = make_plan(request, load_calibrations(store_, request, kNeedScanner | kNeedTcp | kNeedTurntable));
    if (plan.passes.empty()) throw InvalidJob("the plan has no pass within reach");
    for (const auto& pass : plan.passes) {
      cell_.safety.check_table_move(pass.table_angle_deg, cell_.setup.table_speed_deg_s, pass.label);
      cell_.safety.check_linear_move(pass.start_base_from_flange.translation(), pass.end_base_from_flange.translation(),
                                     pass.speed_mm_s, pass.label);
    }
  }

  Json calibrations_used(const Json& request) const override {
    return load_calibrations(store_, request, kNeedScanner | kNeedTcp | kNeedTurntable).ids();
  }

  Json run(JobContext& job, const Json& request) override {
    const CalibrationsInUse in_use = load_calibrations(store_, request, kNeedScanner | kNeedTcp | kNeedTurntable);
    const PassPlan plan = make_plan(request, in_use);
    cell_.devices.require_ready({"robot", "camera", "turntable"});
    frames_.clear();
    const bool continuous = request.value("mode", "continuous") == "continuous";
    const scan::OutputFrame frame = scan::output_frame_from_string(request.value("frame", "base"));
    const Json header = {{"format", kRecordingFormat},
                         {"version", 1},
                         {"job_id", job.job_id()},
                         {"mode", continuous ? "continuous" : "stop_and_go"},
                         {"calibrations", in_use.ids()},
                         {"camera_to_robot_time_offset_s", in_use.camera_to_robot_time_offset_s}};
    CloudOutput output(store_, job.job_id(), frame, header);
    scan::ProfilePipelineOptions options;
    options.stripe = cell_.setup.stripe;
    options.frame = frame;
    options.field = scan::measuring_field(*in_use.scanner->camera, in_use.scanner->laser_plane, cell_.setup.depth_of_field_mm);
    options.worker_threads = std::max(1u, std::min(2u, std::thread::hardware_concurrency()));
    // The camera's settings for the scan: a region of interest around the measuring field unless the cell
    // gives its own, free-run at the frame rate that spaces the profiles as asked (continuous).
    drivers::CameraSettings settings = cell_.setup.camera;
    if (cell_.setup.scan_roi && settings.width == 0 && settings.height == 0) {
      settings = with_field_roi(settings, *in_use.scanner->camera, *options.field);
    }
    settings.trigger_mode = continuous ? drivers::TriggerMode::free_run : drivers::TriggerMode::software;
    if (continuous && request.contains("profile_spacing_mm")) {
      settings.frame_rate_hz = request.value("speed_mm_s", 20.0) / request["profile_spacing_mm"].get<double>();
    }
    // Room for ~0.5 s of frames at 100 frames/s when they are small (a region of interest), to ride out a
    // busy moment without dropping any; bounded by memory (64 MiB) for full frames.
    const auto& sensor = in_use.scanner->camera->image_size();
    const double frame_bytes = static_cast<double>(settings.width > 0 ? settings.width : sensor.width_px) *
                               (settings.height > 0 ? settings.height : sensor.height_px);
    options.queue_frames = static_cast<std::size_t>(std::clamp(64.0 * 1024 * 1024 / frame_bytes, 16.0, 64.0));
    drivers::Robot& robot = *cell_.devices.robot;
    scan::ProfilePipeline pipeline(
        *in_use.scanner->camera, in_use.scanner->laser_plane, cell_calibration(in_use), options,
        [&robot](double robot_time_s) -> std::optional<Isometry3> {
          // The stream's sample after this time may still be on its way: wait for it, briefly.
          if (!robot.wait_for_sample_after(robot_time_s, drivers::deadline_in(500ms))) return std::nullopt;
          const auto samples = drivers::timed_poses(robot.pose_samples(robot_time_s - 0.05, robot_time_s + 0.05));
          return geometry::interpolate_pose_at(samples, robot_time_s, 0.05);
        },
        [&output](const scan::ProcessedProfile& profile) { output.add(profile); });

    drivers::Camera& camera = *cell_.devices.camera;
    const LaserSession laser(camera, settings);
    std::optional<PoseStreamSession> pose_stream;
    if (continuous) pose_stream.emplace(robot, 4);
    const auto camera_before = camera.statistics();
    double table_angle_deg = std::numeric_limits<double>::quiet_NaN();
    for (std::size_t i = 0; i < plan.passes.size(); ++i) {
      const scan::ScanPass& pass = plan.passes[i];
      job.report_progress(double(i) / plan.passes.size(), pass.label);
      if (pass.table_angle_deg != table_angle_deg) {
        move_table(job, cell_, pass.table_angle_deg);
        table_angle_deg = pass.table_angle_deg;
      }
      if (pass.start_joints_deg) {
        // The configuration the planner checked the straight pass from.
        move_robot_to_joints_and_settle(job, cell_, *pass.start_joints_deg);
      } else {
        move_robot_and_settle(job, cell_, pass.start_base_from_flange, cell_.setup.travel_speed_mm_s);
      }
      const double angle_rad = geometry::radians_from_degrees(pass.table_angle_deg);
      if (continuous) {
        scan_continuous(job, pass, angle_rad, pipeline, output);
      } else {
        scan_stop_and_go(job, request, pass, angle_rad, pipeline);
      }
      pipeline.rethrow_if_failed();
    }
    pose_stream.reset();
    pipeline.finish();
    pipeline.rethrow_if_failed();
    const auto statistics = pipeline.statistics();
    const auto camera_after = camera.statistics();
    Json result = output.finish();
    result["passes"] = plan.passes.size();
    result["camera_region"] = {{"offset_x", settings.offset_x}, {"offset_y", settings.offset_y},
                               {"width", settings.width}, {"height", settings.height}};
    result["frames"] = statistics.frames_in;
    result["frames_dropped_by_pipeline"] = statistics.frames_dropped;
    result["frames_without_pose"] = statistics.frames_without_pose;
    result["points_outside_field"] = statistics.points_outside_field;
    const std::uint64_t missing = camera_after.frames_lost - camera_before.frames_lost;
    const std::uint64_t incomplete = camera_after.frames_incomplete - camera_before.frames_incomplete;
    const std::uint64_t dropped = camera_after.frames_dropped - camera_before.frames_dropped;
    result["frames_lost_by_camera"] = missing + incomplete + dropped;
    result["camera_losses"] = {{"frame_ids_missing", missing},
                               {"frames_incomplete", incomplete},
                               {"frames_dropped_by_driver_queue", dropped}};
    result["kept_length_fraction"] = plan.kept_length_fraction;
    // Where each pass's field swept, in the table frame at θ = 0: what the plan could see of the object.
    Json footprint = Json::array();
    for (const auto& pass : plan.passes) {
      const Isometry3 table_from_base =
          (*in_use.base_from_table * geometry::rotation_about_z(geometry::radians_from_degrees(pass.table_angle_deg))).inverse();
      const Vector3 from = table_from_base * (pass.start_base_from_flange * *in_use.flange_from_scanner * options.field->center_mm);
      const Vector3 to = table_from_base * (pass.end_base_from_flange * *in_use.flange_from_scanner * options.field->center_mm);
      footprint.push_back({{"table_angle_deg", pass.table_angle_deg},
                           {"from_table_mm", vector_json(from)},
                           {"to_table_mm", vector_json(to)},
                           {"width_mm", options.field->width_mm},
                           {"depth_of_field_mm", options.field->depth_of_field_mm}});
    }
    result["footprint"] = footprint;
    result["plan_notes"] = plan.notes;
    result["pictures"] = scan_pictures(store_, job.job_id(), "Scan, job " + std::to_string(job.job_id()), result["path"],
                                       scan::to_string(frame), &frames_, cell_.setup.stripe);
    return result;
  }

  void stop_now() override { cell_.devices.stop_motion(); }

 private:
  void scan_continuous(JobContext& job, const scan::ScanPass& pass, double angle_rad, scan::ProfilePipeline& pipeline,
                       CloudOutput& output) {
    drivers::Robot& robot = *cell_.devices.robot;
    const double started_s = drivers::host_monotonic_s();
    try {
      continuous_pass(job, robot, *cell_.devices.camera, pass.end_base_from_flange, pass.speed_mm_s,
                      [&](drivers::Frame& frame) { pipeline.push(to_pipeline_frame(frame, angle_rad)); });
    } catch (...) {
      output.add_pose_samples(robot.pose_samples(started_s - 1.0, drivers::host_monotonic_s()));
      throw;
    }
    output.add_pose_samples(robot.pose_samples(started_s - 1.0, drivers::host_monotonic_s()));
  }

  void scan_stop_and_go(JobContext& job, const Json& request, const scan::ScanPass& pass, double angle_rad,
                        scan::ProfilePipeline& pipeline) {
    drivers::Camera& camera = *cell_.devices.camera;
    camera.start_stream(drivers::deadline_in(3s));
    const double step_mm = request.value("step_mm", 1.0);
    const Vector3 from = pass.start_base_from_flange.translation(), to = pass.end_base_from_flange.translation();
    const int steps = std::max(1, static_cast<int>(std::ceil((to - from).norm() / step_mm)));
    for (int k = 0; k <= steps; ++k) {
      Isometry3 pose = pass.start_base_from_flange;
      pose.translation() = from + (to - from) * (double(k) / steps);
      const drivers::RobotSample sample = move_robot_and_settle(job, cell_, pose, cell_.setup.travel_speed_mm_s);
      drivers::Frame frame = trigger_frame_retrying(camera);
      scan::PipelineFrame input = to_pipeline_frame(frame, angle_rad);
      input.base_from_flange = sample.base_from_flange;
      // Stop-and-go waits for the pipeline rather than drop: nothing here runs at the camera's rate.
      while (!pipeline.push(input)) {
        pipeline.rethrow_if_failed();
        std::this_thread::sleep_for(5ms);
      }
    }
    camera.stop_stream(drivers::deadline_in(3s));
  }

  scan::PipelineFrame to_pipeline_frame(drivers::Frame& frame, double angle_rad) {
    frames_.offer(frame);  // before its pixels move on: a sample for the stripe picture
    scan::PipelineFrame input;
    input.pixels = std::move(frame.pixels);
    input.width_px = frame.width;
    input.height_px = frame.height;
    input.offset_x_px = frame.offset_x;
    input.offset_y_px = frame.offset_y;
    input.format = frame.pixel_format == drivers::PixelFormat::mono8 ? optics::PixelFormat::kMono8
                                                                      : optics::PixelFormat::kMono16;
    input.mid_exposure_time_s = frame.mid_exposure_time_s;
    input.table_angle_rad = angle_rad;
    return input;
  }

  PassPlan make_plan(const Json& request, const CalibrationsInUse& in_use) const {
    PassPlan plan;
    const double speed = request.value("speed_mm_s", 20.0);
    if (request.contains("passes")) {
      if (request.contains("box")) throw InvalidJob("give either 'passes' or 'box', not both");
      const Json& passes = request["passes"];
      if (!passes.is_array() || passes.empty()) throw InvalidJob("'passes' must be a non-empty array");
      for (std::size_t i = 0; i < passes.size(); ++i) {
        const std::string where = "passes[" + std::to_string(i) + "]";
        const Json& item = passes[i];
        scan::ScanPass pass;
        try {
          pass.table_angle_deg = calib::number_from_json(item, "table_angle_deg", where);
          pass.start_base_from_flange = calib::pose_from_json(item.at("start"), where + ".start");
          pass.end_base_from_flange = calib::pose_from_json(item.at("end"), where + ".end");
          pass.speed_mm_s = item.contains("speed_mm_s") ? calib::number_from_json(item, "speed_mm_s", where) : speed;
        } catch (const std::exception& error) {
          throw InvalidJob(where + ": " + error.what());
        }
        pass.label = "pass " + std::to_string(i + 1) + " of " + std::to_string(passes.size());
        plan.passes.push_back(pass);
      }
      return plan;
    }
    if (!request.contains("box")) throw InvalidJob("a scan needs 'passes' or a 'box' {min_table_mm, max_table_mm}");
    scan::ScanPlanOptions options;
    try {
      options.box_min_table_mm = calib::point_from_json(request["box"].at("min_table_mm"), "box.min_table_mm");
      options.box_max_table_mm = calib::point_from_json(request["box"].at("max_table_mm"), "box.max_table_mm");
    } catch (const std::exception& error) {
      throw InvalidJob(std::string("box: ") + error.what());
    }
    if (request.contains("table_angles_deg")) {
      options.table_angles_deg = request["table_angles_deg"].get<std::vector<double>>();
    }
    if (request.contains("scanner_yaw_deg")) {
      const Json& yaw = request["scanner_yaw_deg"];
      if (yaw.is_number()) {
        options.scanner_yaws_deg = {yaw.get<double>()};
      } else if (yaw.is_array() && std::all_of(yaw.begin(), yaw.end(), [](const Json& v) { return v.is_number(); })) {
        options.scanner_yaws_deg = yaw.get<std::vector<double>>();
      } else {
        throw InvalidJob("'scanner_yaw_deg' must be a number or one number per table angle");
      }
    } else if (cell_.setup.scan_scanner_yaw_deg) {
      options.scanner_yaws_deg = {*cell_.setup.scan_scanner_yaw_deg};
    }
    options.kinematics = robot_kinematics(cell_.setup);
    options.overlap = request.value("overlap", options.overlap);
    options.run_in_mm = request.value("run_in_mm", options.run_in_mm);
    options.speed_mm_s = speed;
    options.reach_mm = cell_.setup.reach_mm;
    options.workspace_min_mm = cell_.safety.workspace_min_mm;
    options.workspace_max_mm = cell_.safety.workspace_max_mm;
    try {
      const scan::MeasuringField field =
          scan::measuring_field(*in_use.scanner->camera, in_use.scanner->laser_plane, cell_.setup.depth_of_field_mm);
      const scan::ScanPlan planned = scan::plan_scan(options, field, *in_use.base_from_table, *in_use.flange_from_scanner);
      plan.passes = planned.passes;
      plan.kept_length_fraction = planned.kept_length_fraction;
      plan.notes = planned.notes;
    } catch (const std::invalid_argument& error) {
      throw InvalidJob(error.what());
    }
    return plan;
  }

  CellContext cell_;
  store::CellStore& store_;
  FrameSampler frames_;  // of the job running now (hardware jobs run one at a time)
};

// ---------------------------------------------------------------------------------------------------------
class ValidateJob final : public JobKind {
 public:
  ValidateJob(CellContext cell, store::CellStore& store) : cell_(cell), store_(store) {}
  std::string name() const override { return "validate"; }
  bool uses_hardware() const override { return true; }

  void validate(const Json& request) const override {
    check_request_keys(request, {"angles_deg", "ball_bar", "speed_mm_s"});
    load_calibrations(store_, request, kNeedScanner | kNeedTcp | kNeedTurntable);
    for (const double angle : angles(request)) cell_.safety.check_table_move(angle, cell_.setup.table_speed_deg_s, "table");
  }

  Json calibrations_used(const Json& request) const override {
    return load_calibrations(store_, request, kNeedScanner | kNeedTcp | kNeedTurntable).ids();
  }

  Json run(JobContext& job, const Json& request) override {
    const CalibrationsInUse in_use = load_calibrations(store_, request, kNeedScanner | kNeedTcp | kNeedTurntable);
    cell_.devices.require_ready({"robot", "camera", "turntable"});
    const auto table_angles = angles(request);
    const bool ball_bar = request.value("ball_bar", true);
    const double speed = request.value("speed_mm_s", cell_.setup.travel_speed_mm_s);
    const calib::SyntheticScannerModel scanner = planning_scanner_model(*in_use.scanner, cell_.setup.depth_of_field_mm);
    const scan::CellCalibration calibration = cell_calibration(in_use);
    FrameSampler frames;
    ProfileCamera camera(*cell_.devices.camera, *in_use.scanner, cell_.setup.stripe, &frames);
    camera.start(cell_.setup.camera);
    const std::size_t steps = table_angles.size() + (ball_bar ? 2 : 0);
    std::size_t step = 0;
    // The merged sphere: each view through equation (15) to base at θ = 0.
    std::vector<Vector3> merged;
    const double search_radius_mm = cell_.setup.sphere_radius_mm + cell_.setup.sphere_search_margin_mm;
    for (std::size_t a = 0; a < table_angles.size(); ++a) {
      const double angle = table_angles[a];
      const double yaw = a < cell_.setup.validation_scanner_yaws_deg.size() ? cell_.setup.validation_scanner_yaws_deg[a]
                                                                            : cell_.setup.validation_scanner_yaws_deg.back();
      job.report_progress(0.9 * double(step++) / steps, "sphere at table " + std::to_string(static_cast<int>(angle)) + "°");
      move_table(job, cell_, angle);
      const double angle_rad = geometry::radians_from_degrees(angle);
      const Vector3 center = *in_use.base_from_table *
                             (geometry::rotation_about_z(angle_rad) * cell_.setup.validation_sphere_table_mm);
      for (const auto& pose : calib::plan_sphere_sweep(center, cell_.setup.sphere_radius_mm, calibration.flange_from_scanner,
                                                       scanner, static_cast<std::size_t>(cell_.setup.sweep_profiles),
                                                       scanner_rotation_for_yaw(yaw))) {
        const auto reached = move_robot_or_skip(job, cell_, pose, speed);
        if (!reached) continue;
        const Isometry3 out = scan::output_from_scanner(calibration, reached->base_from_flange, angle_rad,
                                                        scan::OutputFrame::kBaseAtZero);
        const Isometry3 base_from_scanner = reached->base_from_flange * calibration.flange_from_scanner;
        for (const auto& p : points_near(camera.take().points_scanner_mm, base_from_scanner, center, search_radius_mm)) {
          merged.push_back(out * p);
        }
      }
    }
    move_table(job, cell_, 0.0);
    Json result;
    const scan::MergedSphereValidation sphere = scan::validate_merged_sphere(merged, cell_.setup.sphere_radius_mm);
    result["merged_sphere"] = {{"angles_deg", table_angles},
                               {"points", merged.size()},
                               {"d_system_mm", sphere.d_system_mm},
                               {"radius_error_mm", sphere.radius_error_mm},
                               {"center_base_mm", vector_json(sphere.fit.center_mm)}};
    if (ball_bar) {
      std::vector<Vector3> bar_points;
      for (const Vector3& ball : {cell_.setup.ball_bar_a_base_mm, cell_.setup.ball_bar_b_base_mm}) {
        job.report_progress(0.9 * double(step++) / steps, "ball bar");
        for (const auto& pose : calib::plan_sphere_sweep(ball, cell_.setup.ball_radius_mm, calibration.flange_from_scanner,
                                                         scanner, static_cast<std::size_t>(cell_.setup.sweep_profiles),
                                                         scanner_rotation_for_yaw(cell_.setup.ball_bar_scanner_yaw_deg))) {
          const auto reached = move_robot_or_skip(job, cell_, pose, speed);
          if (!reached) continue;
          const Isometry3 base_from_scanner = reached->base_from_flange * calibration.flange_from_scanner;
          const double ball_search_mm = cell_.setup.ball_radius_mm + cell_.setup.sphere_search_margin_mm;
          for (const auto& p : points_near(camera.take().points_scanner_mm, base_from_scanner, ball, ball_search_mm)) {
            bar_points.push_back(base_from_scanner * p);
          }
        }
      }
      const scan::BallBarValidation bar =
          scan::validate_ball_bar(bar_points, cell_.setup.ball_bar_a_base_mm, cell_.setup.ball_bar_b_base_mm,
                                  cell_.setup.ball_radius_mm, cell_.setup.ball_bar_length_mm);
      result["ball_bar"] = {{"points", bar_points.size()},
                            {"measured_length_mm", bar.measured_length_mm},
                            {"certified_length_mm", cell_.setup.ball_bar_length_mm},
                            {"length_error_mm", bar.length_error_mm}};
    }
    camera.stop();
    // The merged sphere as a cloud, to look at.
    store::CloudRecord record;
    record.job_id = job.job_id();
    record.path = "clouds/job-" + std::to_string(job.job_id()) + "-merged-sphere.ply";
    record.format = "ply";
    record.frame = "base";
    {
      scan::StreamingPlyWriter writer((store_.state_directory() / record.path).string());
      writer.add(merged);
      record.size_bytes = writer.finish();
    }
    record.point_count = static_cast<std::int64_t>(merged.size());
    record.complete = true;
    record.crc32_hex = crc32_of_file(store_.state_directory() / record.path);
    result["cloud_id"] = store_.add_cloud(record);
    result["pictures"] = scan_pictures(store_, job.job_id(), "Validation, job " + std::to_string(job.job_id()) + ": the merged sphere",
                                       record.path, "base", &frames, cell_.setup.stripe);
    return result;
  }

  void stop_now() override { cell_.devices.stop_motion(); }

 private:
  std::vector<double> angles(const Json& request) const {
    if (!request.contains("angles_deg")) return cell_.setup.validation_angles_deg;
    if (!request["angles_deg"].is_array() || request["angles_deg"].empty()) {
      throw InvalidJob("'angles_deg' must be a non-empty array");
    }
    return request["angles_deg"].get<std::vector<double>>();
  }

  CellContext cell_;
  store::CellStore& store_;
};

// ---------------------------------------------------------------------------------------------------------
class ReprocessJob final : public JobKind {
 public:
  explicit ReprocessJob(store::CellStore& store) : store_(store) {}
  std::string name() const override { return "reprocess"; }
  bool uses_hardware() const override { return false; }

  void validate(const Json& request) const override {
    check_request_keys(request, {"scan_job_id", "frame"});
    if (!request.contains("scan_job_id") || !request["scan_job_id"].is_number_integer()) {
      throw InvalidJob("'scan_job_id' must name the scan job whose profiles to reprocess");
    }
    const auto job = store_.job(request["scan_job_id"].get<std::int64_t>());
    if (!job || job->kind != "scan") throw InvalidJob("job " + request["scan_job_id"].dump() + " is not a scan job");
    if (!std::filesystem::exists(recording_path(job->id))) {
      throw InvalidJob("scan job " + std::to_string(job->id) + " has no recording");
    }
    try {
      scan::output_frame_from_string(request.value("frame", "base"));
    } catch (const std::exception&) {
      throw InvalidJob("'frame' must be base or table");
    }
    load_calibrations(store_, request, kNeedScanner | kNeedTcp | kNeedTurntable);
  }

  Json calibrations_used(const Json& request) const override {
    return load_calibrations(store_, request, kNeedScanner | kNeedTcp | kNeedTurntable).ids();
  }

  Json run(JobContext& job, const Json& request) override {
    const CalibrationsInUse in_use = load_calibrations(store_, request, kNeedScanner | kNeedTcp | kNeedTurntable);
    const std::int64_t source = request["scan_job_id"].get<std::int64_t>();
    const scan::OutputFrame frame = scan::output_frame_from_string(request.value("frame", "base"));
    const std::filesystem::path path = recording_path(source);
    // The pose stream first (its samples follow the profiles of each pass in the file).
    std::vector<geometry::TimedPose> stream;
    std::int64_t lines = 0;
    {
      std::ifstream file(path);
      std::string line;
      while (std::getline(file, line)) {
        ++lines;
        if (line.find("\"pose\"") == std::string::npos) continue;
        const Json pose = Json::parse(line)["pose"];
        stream.push_back({pose.at("time_s").get<double>(), calib::pose_from_json(pose, "pose")});
      }
    }
    std::sort(stream.begin(), stream.end(), [](const auto& a, const auto& b) { return a.time_s < b.time_s; });
    const scan::CellCalibration calibration = cell_calibration(in_use);
    CloudOutput output(store_, job.job_id(), frame,
                       {{"format", kRecordingFormat}, {"version", 1}, {"job_id", job.job_id()},
                        {"reprocessed_from_job", source}, {"calibrations", in_use.ids()}});
    std::ifstream file(path);
    std::string line;
    std::int64_t done = 0;
    std::uint64_t skipped = 0;
    while (std::getline(file, line)) {
      ++done;
      if (done % 500 == 0) job.report_progress(double(done) / lines, "profile " + std::to_string(done));
      if (line.find("\"profile\"") == std::string::npos) continue;
      job.check_cancelled();
      const Json profile = Json::parse(line)["profile"];
      scan::ProcessedProfile out;
      out.mid_exposure_time_s = profile.at("time_s").get<double>();
      out.table_angle_rad = geometry::radians_from_degrees(profile.at("table_angle_deg").get<double>());
      if (profile.contains("base_from_flange")) {
        out.base_from_flange = calib::pose_from_json(profile["base_from_flange"], "base_from_flange");
      }
      // A continuous scan's pose comes from the stream, with this calibration's time offset.
      if (!out.base_from_flange || !stream.empty()) {
        const auto looked_up = geometry::interpolate_pose_at(
            stream, out.mid_exposure_time_s - calibration.camera_to_robot_time_offset_s, 0.05);
        if (looked_up) out.base_from_flange = looked_up;
      }
      if (!out.base_from_flange) {
        ++skipped;
        continue;
      }
      const Isometry3 output_from_scanner =
          scan::output_from_scanner(calibration, *out.base_from_flange, out.table_angle_rad, frame);
      for (const Json& pixel : profile.at("stripe")) {
        const Eigen::Vector2d uv(pixel[0].get<double>(), pixel[1].get<double>());
        out.stripe_pixels.emplace_back(static_cast<float>(uv.x()), static_cast<float>(uv.y()));
        if (const auto p = optics::triangulate(*in_use.scanner->camera, in_use.scanner->laser_plane, uv)) {
          out.points_out_mm.push_back(output_from_scanner * *p);
        }
      }
      output.add(out);
    }
    Json result = output.finish();
    result["source_job_id"] = source;
    result["profiles_without_pose"] = skipped;
    result["pictures"] = scan_pictures(store_, job.job_id(), "Reprocessed scan, job " + std::to_string(job.job_id()),
                                       result["path"], scan::to_string(frame), nullptr, optics::StripeExtractorOptions{});
    return result;
  }

 private:
  std::filesystem::path recording_path(std::int64_t job_id) const {
    return store_.state_directory() / "recordings" / ("job-" + std::to_string(job_id) + "-profiles.jsonl");
  }
  store::CellStore& store_;
};

}  // namespace

std::unique_ptr<JobKind> make_scan_job(CellContext cell, store::CellStore& store) {
  return std::make_unique<ScanJob>(cell, store);
}
std::unique_ptr<JobKind> make_validate_job(CellContext cell, store::CellStore& store) {
  return std::make_unique<ValidateJob>(cell, store);
}
std::unique_ptr<JobKind> make_reprocess_job(store::CellStore& store) {
  return std::make_unique<ReprocessJob>(store);
}

}  // namespace scancell::jobs
