#include "scan/profile_pipeline.h"

#include <stdexcept>

namespace scancell::scan {

void ProfilePipelineOptions::Check() const {
  if (worker_threads < 1 || worker_threads > 64) throw std::invalid_argument("worker_threads must be in [1, 64]");
  if (queue_frames < 1) throw std::invalid_argument("queue_frames must be at least 1");
  stripe.Check();
}

ProfilePipeline::ProfilePipeline(const optics::CameraModel& camera, const optics::LaserPlane& plane,
                                 const CellCalibration& calibration, const ProfilePipelineOptions& options,
                                 PoseLookup pose_lookup, Sink sink)
    : camera_(camera),
      plane_(plane),
      calibration_(calibration),
      options_(options),
      pose_lookup_(std::move(pose_lookup)),
      sink_(std::move(sink)) {
  options_.Check();
  calibration_.Check();
  for (int i = 0; i < options_.worker_threads; ++i) workers_.emplace_back([this] { work(); });
}

ProfilePipeline::~ProfilePipeline() { finish(); }

bool ProfilePipeline::push(PipelineFrame frame) {
  {
    std::lock_guard lock(mutex_);
    ++statistics_.frames_in;
    if (finishing_ || error_ || queue_.size() >= options_.queue_frames) {
      ++statistics_.frames_dropped;
      return false;
    }
    queue_.push_back(std::move(frame));
  }
  changed_.notify_one();
  return true;
}

void ProfilePipeline::finish() {
  {
    std::lock_guard lock(mutex_);
    finishing_ = true;
  }
  changed_.notify_all();
  for (auto& worker : workers_) {
    if (worker.joinable()) worker.join();
  }
}

void ProfilePipeline::rethrow_if_failed() {
  std::lock_guard lock(mutex_);
  if (error_) std::rethrow_exception(error_);
}

ProfilePipelineStatistics ProfilePipeline::statistics() const {
  std::lock_guard lock(mutex_);
  return statistics_;
}

void ProfilePipeline::work() {
  optics::StripeExtractor extractor(options_.stripe);  // one per worker: it keeps scratch buffers
  std::vector<optics::StripePoint> stripe;
  ProcessedProfile profile;
  while (true) {
    PipelineFrame frame;
    {
      std::unique_lock lock(mutex_);
      changed_.wait(lock, [this] { return finishing_ || !queue_.empty(); });
      if (queue_.empty()) return;  // finishing, and nothing left
      frame = std::move(queue_.front());
      queue_.pop_front();
    }
    try {
      optics::ImageView view;
      view.data = frame.pixels.data();
      view.width_px = frame.width_px;
      view.height_px = frame.height_px;
      view.format = frame.format;
      view.stride_bytes = static_cast<std::ptrdiff_t>(frame.width_px) * view.bytes_per_pixel();
      extractor.extract(view, stripe);
      // The robot's time of this frame: t_robot = t_camera − offset (§2.6).
      const double robot_time_s = frame.mid_exposure_time_s - calibration_.camera_to_robot_time_offset_s;
      const std::optional<Isometry3> base_from_flange =
          frame.base_from_flange ? frame.base_from_flange : pose_lookup_(robot_time_s);
      profile.mid_exposure_time_s = frame.mid_exposure_time_s;
      profile.table_angle_rad = frame.table_angle_rad;
      profile.base_from_flange = base_from_flange;
      profile.stripe_pixels.clear();
      profile.points_out_mm.clear();
      const Isometry3 output_from_scanner =
          base_from_flange
              ? scan::output_from_scanner(calibration_, *base_from_flange, frame.table_angle_rad, options_.frame)
              : Isometry3::Identity();
      std::uint64_t outside_field = 0;
      for (auto& point : stripe) {
        if (!point.valid) continue;
        point.u_px += static_cast<float>(frame.offset_x_px);
        point.v_px += static_cast<float>(frame.offset_y_px);
        profile.stripe_pixels.emplace_back(point.u_px, point.v_px);
        if (!base_from_flange) continue;
        if (const auto p = optics::triangulate(camera_, plane_, {point.u_px, point.v_px})) {
          if (options_.field && std::abs((*p - options_.field->center_mm).dot(options_.field->depth_direction)) >
                                    0.5 * options_.field->depth_of_field_mm) {
            ++outside_field;
            continue;
          }
          profile.points_out_mm.push_back(output_from_scanner * *p);
        }
      }
      {
        std::lock_guard lock(mutex_);
        statistics_.points_outside_field += outside_field;
        if (!base_from_flange) ++statistics_.frames_without_pose;
        ++statistics_.profiles;
        statistics_.points += profile.points_out_mm.size();
      }
      std::lock_guard sink_lock(sink_mutex_);
      sink_(profile);
    } catch (...) {
      std::lock_guard lock(mutex_);
      if (!error_) error_ = std::current_exception();
      queue_.clear();
    }
  }
}

}  // namespace scancell::scan
