// The in-process robot: drivers::Robot over the world's SimulatedRobot, with drivers/abb's semantics.

#include <algorithm>
#include <cmath>
#include <deque>
#include <optional>
#include <thread>

#include "drivers/abb/scanlink_protocol.h"
#include "geometry/abb_pose.h"
#include "simulators/in_process_link.h"

namespace scancell::simulators {
namespace {

using drivers::Deadline;
using drivers::DeviceError;
using drivers::DeviceErrorKind;
using drivers::DeviceState;
using drivers::HostClock;
using drivers::MoveId;

// How often a wait for the end of a move looks at the controller (host time); a move's end is stamped with
// its exact time whatever this is.
constexpr auto kMotionPoll = std::chrono::milliseconds(2);
// A stream more than this far behind its schedule (wall seconds: the process was stopped) restarts the
// schedule instead of catching up; shorter stalls (a busy machine) are caught up, so the rate holds.
constexpr double kMaxStreamLagWallS = 1.0;

class InProcessRobot final : public drivers::Robot {
 public:
  InProcessRobot(std::string name, std::shared_ptr<InProcessCell> cell, InProcessLink& link, InProcessRobotOptions options)
      : Robot(std::move(name)), cell_(std::move(cell)), link_(link), options_(options) {
    stream_thread_ = std::thread([this] { stream_loop(); });
  }

  ~InProcessRobot() override {
    {
      std::lock_guard lock(mutex_);
      shutting_down_ = true;
    }
    changed_.notify_all();
    stream_thread_.join();
  }

  void connect(Deadline deadline) override {
    {
      std::lock_guard lock(mutex_);
      state_ = DeviceState::connecting;
    }
    try {
      const std::uint64_t generation = link_.open(deadline, "connect");
      // As after every (re)connect of the real link: the state first, and a move the old link left is being
      // stopped by the controller: wait until the robot is still.
      for (;;) {
        link_.request(generation, "STATUS", deadline);
        if (!robot().moving(world_now())) break;
        if (HostClock::now() + kMotionPoll >= deadline) {
          throw DeviceError(name(), DeviceErrorKind::timeout, "the robot is still moving after the reconnect");
        }
        std::this_thread::sleep_for(kMotionPoll);
      }
      const std::int32_t last_status = robot().last_move_status();
      const RobotOptions& controller = robot().options();
      std::lock_guard lock(mutex_);
      generation_ = generation;
      connected_ = true;
      state_ = DeviceState::ready;
      info_ = "robot_type=" + controller.robot_type + ";serial=" + controller.serial +
              ";robotware=" + controller.robotware + ";module=scancell in-process";
      detail_ = info_ + (last_status != 0 ? " [last move: " + drivers::abb::status_text(last_status) + "]" : "");
      if (stream_period_ms_ > 0) restart_stream_locked();
    } catch (...) {
      std::lock_guard lock(mutex_);
      connected_ = false;
      state_ = DeviceState::disconnected;
      throw;
    }
  }

  void disconnect() override {
    std::lock_guard lock(mutex_);
    if (connected_ && link_.intact(generation_) && move_ && !move_->ended && move_->generation == generation_) {
      robot().stop(world_now());
    }
    connected_ = false;
    state_ = DeviceState::disconnected;
    stream_period_ms_ = 0;
    changed_.notify_all();
  }

  DeviceState state() const override {
    std::lock_guard lock(mutex_);
    if (!connected_) return state_;
    if (!link_.intact(generation_)) return DeviceState::fault;
    if ((move_ && !move_->ended && move_->generation == generation_) || stream_period_ms_ > 0) return DeviceState::busy;
    return DeviceState::ready;
  }

  std::string state_detail() const override {
    std::lock_guard lock(mutex_);
    if (connected_ && !link_.intact(generation_)) return "link lost: the connection to the controller dropped";
    return detail_;
  }

  std::string info(Deadline deadline) override {
    const std::uint64_t generation = usable("INFO");
    link_.request(generation, "INFO", deadline);
    if (robot().moving(world_now())) {
      throw DeviceError(name(), DeviceErrorKind::refused, "INFO refused: " + drivers::abb::status_text(kAbbBusy), kAbbBusy);
    }
    std::lock_guard lock(mutex_);
    return info_;
  }

  drivers::RobotStatus status(Deadline deadline) override {
    link_.request(usable("STATUS"), "STATUS", deadline);
    drivers::RobotStatus status;
    status.flags = drivers::RobotFlags::from_bits(robot().flags(world_now()));
    status.last_move_status = robot().last_move_status();
    return status;
  }

  drivers::RobotSample get_pose(Deadline deadline) override {
    link_.request(usable("GET_POSE"), "GET_POSE", deadline);
    const double now = world_now();
    drivers::RobotSample sample = to_sample(robot().sample(now), now);
    sample.flags = {};
    return sample;
  }

  MoveId move_linear(const geometry::Isometry3& base_from_flange, double speed_mm_s, Deadline deadline) override {
    if (!std::isfinite(speed_mm_s) || speed_mm_s <= 0.0 || speed_mm_s > options_.max_speed_mm_s) {
      throw DeviceError(name(), DeviceErrorKind::refused,
                        "speed " + std::to_string(speed_mm_s) + " mm/s is outside the driver's limit (0, " +
                            std::to_string(options_.max_speed_mm_s) + "]",
                        kAbbOutsideLimits);
    }
    const geometry::AbbPose pose = geometry::abb_pose_from_isometry(base_from_flange);
    if (const std::string problem = geometry::check_abb_pose(pose); !problem.empty()) {
      throw DeviceError(name(), DeviceErrorKind::refused, "target pose: " + problem, kAbbBadMessage);
    }
    return start_move("MOVE_L", deadline, [&](std::uint32_t sequence, double now) {
      return robot().start_linear(geometry::isometry_from_abb_pose(pose), speed_mm_s, sequence, now);
    });
  }

  MoveId move_joints(const drivers::JointsDeg& joints_deg, double speed_percent, Deadline deadline) override {
    if (!std::isfinite(speed_percent) || speed_percent <= 0.0 || speed_percent > 100.0) {
      throw DeviceError(name(), DeviceErrorKind::refused, "speed_percent must be in (0, 100]", kAbbBadMessage);
    }
    for (double joint : joints_deg) {
      if (!std::isfinite(joint)) throw DeviceError(name(), DeviceErrorKind::refused, "joint target not finite");
    }
    return start_move("MOVE_J", deadline, [&](std::uint32_t sequence, double now) {
      return robot().start_joint(joints_deg, speed_percent, sequence, now);
    });
  }

  drivers::RobotMoveResult wait_move(MoveId id, Deadline deadline) override {
    std::unique_lock lock(mutex_);
    if (!move_ || move_->id != id) {
      throw std::invalid_argument("robot: move " + std::to_string(id) + " is not the latest move");
    }
    for (;;) {
      if (move_->ended) break;
      if (!link_.intact(move_->generation)) {
        throw DeviceError(name(), DeviceErrorKind::link_lost,
                          "the link dropped during the move; the controller stops it");
      }
      const double now = world_now();
      if (auto done = robot().take_motion_done(now)) {
        if (done->sequence == move_->sequence) {
          move_->ended = true;
          move_->end_status = done->status;
          move_->rapid_error = done->rapid_error;
          move_->end.controller_time_s = done->controller_time_s;
          move_->end.time_s = cell_->host_time_s(world_from_controller(done->controller_time_s));
          move_->end.base_from_flange = geometry::isometry_from_abb_pose(done->pose);
          continue;
        }
      }
      if (HostClock::now() >= deadline) {
        throw DeviceError(name(), DeviceErrorKind::timeout, "move still running at the deadline (not stopped)");
      }
      auto wake = HostClock::now() + kMotionPoll;
      if (const auto end_s = robot().motion_end_s(now)) {
        wake = std::max(wake, cell_->clock().wall_at(*end_s));
        wake = std::min(wake, HostClock::now() + std::chrono::milliseconds(20));  // still look at the link
      }
      changed_.wait_until(lock, std::min(wake, deadline));
    }
    if (move_->end_status == kAbbOk || move_->end_status == kAbbStopped) {
      return {move_->end_status == kAbbOk, move_->end};
    }
    std::string message = "move ended with " + drivers::abb::status_text(move_->end_status);
    if (move_->end_status == kAbbControllerError) message += " (RAPID error " + std::to_string(move_->rapid_error) + ")";
    throw DeviceError(name(), DeviceErrorKind::motion_failed, message, move_->end_status);
  }

  void stop(Deadline deadline) override {
    // The stream port's request: never blocked by a move.
    link_.request(usable("STOP"), "STOP", deadline);
    robot().stop(world_now());
    changed_.notify_all();
  }

  void start_pose_stream(int period_ms, Deadline deadline) override {
    if (period_ms < 4) throw std::invalid_argument("robot: pose stream period must be >= 4 ms");
    link_.request(usable("STREAM_START"), "STREAM_START", deadline);
    std::lock_guard lock(mutex_);
    stream_period_ms_ = period_ms;
    restart_stream_locked();
  }

  void stop_pose_stream(Deadline deadline) override {
    std::uint64_t generation = 0;
    {
      std::lock_guard lock(mutex_);
      // The controller has sent every sample due before it reads STREAM_STOP.
      catch_up_locked(world_now());
      stream_period_ms_ = 0;
      changed_.notify_all();
      if (!connected_) return;
      generation = generation_;
    }
    link_.request(generation, "STREAM_STOP", deadline);
  }

  std::vector<drivers::RobotSample> pose_samples(double from_s, double to_s) const override {
    std::lock_guard lock(mutex_);
    catch_up_locked(world_now());
    std::vector<drivers::RobotSample> result;
    for (const auto& sample : history_) {
      if (sample.time_s >= from_s && sample.time_s <= to_s) result.push_back(sample);
    }
    return result;
  }

  bool wait_for_sample_after(double time_s, Deadline deadline) override {
    std::unique_lock lock(mutex_);
    for (;;) {
      catch_up_locked(world_now());
      if (!history_.empty() && history_.back().time_s >= time_s) return true;
      if (HostClock::now() >= deadline) return false;
      changed_.wait_until(lock, std::min(deadline, HostClock::now() + kMotionPoll));
    }
  }

 private:
  struct ActiveMove {
    MoveId id = 0;
    std::uint32_t sequence = 0;
    std::uint64_t generation = 0;
    bool ended = false;
    std::int32_t end_status = 0;
    std::int32_t rapid_error = 0;
    drivers::RobotSample end;
  };

  SimulatedRobot& robot() const { return cell_->world().robot(); }
  double world_now() const { return cell_->clock().now_s(); }

  double world_from_controller(double controller_time_s) const {
    const RobotOptions& controller = robot().options();
    return (controller_time_s - controller.clock_offset_s) / (1.0 + controller.clock_drift_ppm * 1e-6);
  }

  drivers::RobotSample to_sample(const RobotSample& reported, double world_s) const {
    drivers::RobotSample sample;
    sample.controller_time_s = reported.controller_time_s;
    sample.time_s = cell_->host_time_s(world_s);
    sample.base_from_flange = geometry::isometry_from_abb_pose(reported.pose);
    sample.joints_deg = reported.joints_deg;
    sample.flags = drivers::RobotFlags::from_bits(reported.flags);
    return sample;
  }

  // The link generation of a usable connection; throws not_connected or link_lost.
  std::uint64_t usable(const char* what) const {
    std::lock_guard lock(mutex_);
    if (!connected_) throw DeviceError(name(), DeviceErrorKind::not_connected, std::string(what) + ": not connected");
    if (!link_.intact(generation_)) link_.throw_lost(what);
    return generation_;
  }

  template <typename Start>
  MoveId start_move(const char* what, Deadline deadline, Start&& start) {
    const std::uint64_t generation = usable(what);
    {
      std::lock_guard lock(mutex_);
      if (move_ && !move_->ended && link_.intact(move_->generation)) {
        throw DeviceError(name(), DeviceErrorKind::refused, "a move is already running", kAbbBusy);
      }
    }
    link_.request(generation, what, deadline);
    std::lock_guard lock(mutex_);
    const std::uint32_t sequence = next_sequence_++;
    const std::int32_t status = start(sequence, world_now());
    if (status != kAbbOk) {
      throw DeviceError(name(), DeviceErrorKind::refused, std::string(what) + " refused: " + drivers::abb::status_text(status),
                        status);
    }
    ActiveMove move;
    move.id = next_move_id_++;
    move.sequence = sequence;
    move.generation = generation;
    move_ = move;
    return move.id;
  }

  void restart_stream_locked() {
    // STREAM_START (again) restarts the schedule and the count.
    stream_next_s_ = world_now();
    stream_count_ = 0;
    changed_.notify_all();
  }

  bool streaming_locked() const { return stream_period_ms_ > 0 && connected_ && link_.intact(generation_); }

  // The pose stream: the controller reads the pose at every tick of the requested period of world time,
  // whatever the host does. The samples due by `now` are produced here, by the stream thread on time or,
  // when it woke late (a busy host), by whoever asks for samples, so the history has no gap; a dropped link
  // stops the stream (the real stream socket closes) until connect() starts it again.
  void catch_up_locked(double now) const {
    if (!streaming_locked()) return;
    const double period_s = stream_period_ms_ * 1e-3;
    if (stream_next_s_ < now - kMaxStreamLagWallS * cell_->clock().time_scale()) stream_next_s_ = now;
    bool produced = false;
    while (stream_next_s_ <= now) {
      const double tick_s = std::max(stream_next_s_, stream_last_s_ + 1e-6);  // strictly increasing
      stream_last_s_ = tick_s;
      drivers::RobotSample sample = to_sample(robot().sample(tick_s), tick_s);
      sample.sequence = stream_count_++;
      history_.push_back(sample);
      while (history_.size() > static_cast<std::size_t>(options_.history_samples)) history_.pop_front();
      stream_next_s_ += period_s;
      produced = true;
    }
    if (produced) changed_.notify_all();
  }

  void stream_loop() {
    std::unique_lock lock(mutex_);
    for (;;) {
      changed_.wait(lock, [&] { return shutting_down_ || streaming_locked(); });
      if (shutting_down_) return;
      catch_up_locked(world_now());
      changed_.wait_until(lock, cell_->clock().wall_at(stream_next_s_));
    }
  }

  std::shared_ptr<InProcessCell> cell_;
  InProcessLink& link_;
  InProcessRobotOptions options_;
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  bool connected_ = false;
  DeviceState state_ = DeviceState::disconnected;
  std::uint64_t generation_ = 0;
  std::string info_;
  std::string detail_;
  std::optional<ActiveMove> move_;
  MoveId next_move_id_ = 1;
  std::uint32_t next_sequence_ = 1;
  int stream_period_ms_ = 0;
  // The stream's schedule and history: mutable, since whoever looks at the history first has the samples
  // due by then produced (catch_up_locked).
  mutable double stream_next_s_ = 0.0;   // world time of the next tick
  mutable double stream_last_s_ = -1.0;  // world time of the last sample
  mutable std::uint32_t stream_count_ = 0;
  mutable std::deque<drivers::RobotSample> history_;
  bool shutting_down_ = false;
  std::thread stream_thread_;
};

}  // namespace

std::unique_ptr<drivers::Robot> make_in_process_robot(const std::string& name, std::shared_ptr<InProcessCell> cell,
                                                      InProcessLink& link, const InProcessRobotOptions& options) {
  return std::make_unique<InProcessRobot>(name, std::move(cell), link, options);
}

}  // namespace scancell::simulators
