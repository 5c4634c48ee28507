#include "jobs/job_runner.h"

#include <gtest/gtest.h>

#include <set>
#include <thread>

#include "support/temp_directory.h"

namespace scancell::jobs {
namespace {

using Json = nlohmann::json;
using namespace std::chrono_literals;

// A job that counts `steps` steps of `step_ms`, optionally pausing for the operator halfway.
class CountingJob : public JobKind {
 public:
  explicit CountingJob(bool hardware = true, std::string name = "count")
      : hardware_(hardware), name_(std::move(name)) {}
  std::string name() const override { return name_; }
  bool uses_hardware() const override { return hardware_; }
  void validate(const Json& request) const override {
    if (!request.contains("steps") || !request["steps"].is_number_integer() || request["steps"] < 1) {
      throw InvalidJob("'steps' must be a positive integer");
    }
    if (request.value("unsafe", false)) throw UnsafeMotion("target outside the workspace box");
  }
  Json run(JobContext& context, const Json& request) override {
    const int steps = request["steps"];
    for (int i = 0; i < steps; ++i) {
      context.check_cancelled();
      if (request.value("fail_at", -1) == i) throw std::runtime_error("robot: link lost during move");
      if (request.value("fail_when_stopped", false) && stops.load() > 0)
        throw std::runtime_error("robot: move stopped");
      if (request.value("operator_at", -1) == i) context.wait_for_operator("raise the sphere to the upper mount");
      std::this_thread::sleep_for(std::chrono::milliseconds(request.value("step_ms", 5)));
      context.report_progress(double(i + 1) / steps, "step " + std::to_string(i + 1));
    }
    return {{"counted", steps}};
  }
  void stop_now() override { ++stops; }
  std::atomic<int> stops{0};

 private:
  bool hardware_;
  std::string name_;
};

class JobRunnerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto counting = std::make_unique<CountingJob>();
    counting_job = counting.get();
    runner.add_kind(std::move(counting));
    runner.add_kind(std::make_unique<CountingJob>(false, "offline_count"));
    runner.start();
  }
  std::string wait_for_state(std::int64_t id, const std::set<std::string>& states,
                             std::chrono::milliseconds timeout = 10s) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      const std::string state = store.job(id)->state;
      if (states.count(state)) return state;
      std::this_thread::sleep_for(5ms);
    }
    return store.job(id)->state;
  }
  testing::TempDirectory directory;
  store::CellStore store{directory.path()};
  std::mutex seen_mutex;
  std::vector<std::string> seen_states;
  JobRunner runner{store, [this](const store::JobRecord& job) {
                     std::lock_guard lock(seen_mutex);
                     seen_states.push_back(job.state);
                   }};
  CountingJob* counting_job = nullptr;
};

// The hardware lane held from outside a job (a camera preview): a hardware job submitted meanwhile waits
// until the work is done, an offline job does not; while a hardware job runs the lane cannot be held.
TEST_F(JobRunnerTest, HardwareLaneHeldByOutsideWorkDelaysHardwareJobsOnly) {
  std::int64_t hardware_id = 0, offline_id = 0;
  std::string hardware_state_during, offline_state_during;
  const bool ran = runner.run_while_hardware_idle([&] {
    EXPECT_FALSE(runner.hardware_idle());
    EXPECT_FALSE(runner.run_while_hardware_idle([] {})) << "held twice";
    hardware_id = runner.submit("count", {{"steps", 1}});
    offline_id = runner.submit("offline_count", {{"steps", 1}});
    offline_state_during = wait_for_state(offline_id, {"succeeded"}, 5s);
    std::this_thread::sleep_for(200ms);
    hardware_state_during = store.job(hardware_id)->state;
  });
  EXPECT_TRUE(ran);
  EXPECT_EQ(offline_state_during, "succeeded");
  EXPECT_EQ(hardware_state_during, "queued");
  EXPECT_EQ(wait_for_state(hardware_id, {"succeeded"}), "succeeded");

  // Long enough (10 s) that a loaded machine cannot finish it before it is cancelled.
  const auto slow = runner.submit("count", {{"steps", 1000}, {"step_ms", 10}});
  ASSERT_EQ(wait_for_state(slow, {"running"}), "running");
  bool called = false;
  EXPECT_FALSE(runner.run_while_hardware_idle([&] { called = true; }));
  EXPECT_FALSE(called);
  runner.cancel(slow);
  EXPECT_EQ(wait_for_state(slow, {"cancelled"}), "cancelled");
  // The job is on record as cancelled a moment before its lane is free again.
  const auto until = std::chrono::steady_clock::now() + 5s;
  while (!runner.hardware_idle() && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(5ms);
  ASSERT_TRUE(runner.hardware_idle());
  // An exception from the work releases the lane.
  EXPECT_THROW(runner.run_while_hardware_idle([] { throw std::runtime_error("camera gone"); }), std::runtime_error);
  EXPECT_TRUE(runner.hardware_idle());
}

TEST_F(JobRunnerTest, RunsAJobToSuccessWithProgress) {
  const auto id = runner.submit("count", {{"steps", 20}});
  EXPECT_EQ(wait_for_state(id, {"succeeded", "failed"}), "succeeded");
  const auto job = *store.job(id);
  EXPECT_EQ(job.result["counted"], 20);
  EXPECT_DOUBLE_EQ(job.progress["fraction"].get<double>(), 1.0);
  // The listener hears of the end just after the store records it.
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  while (std::chrono::steady_clock::now() < deadline) {
    {
      std::lock_guard lock(seen_mutex);
      if (!seen_states.empty() && seen_states.back() == "succeeded") break;
    }
    std::this_thread::sleep_for(5ms);
  }
  std::lock_guard lock(seen_mutex);
  EXPECT_EQ(seen_states.front(), "queued");
  EXPECT_EQ(seen_states.back(), "succeeded");
  EXPECT_NE(std::find(seen_states.begin(), seen_states.end(), "running"), seen_states.end());
}

// However long ago the last progress report was, a finished job's elapsed_s is its whole run time.
TEST_F(JobRunnerTest, FinishedJobsKeepTheirRunTime) {
  const auto failing = runner.submit("count", {{"steps", 4}, {"step_ms", 100}, {"fail_at", 3}});
  EXPECT_EQ(wait_for_state(failing, {"succeeded", "failed"}), "failed");
  const auto failed = *store.job(failing);
  EXPECT_GE(failed.progress["elapsed_s"].get<double>(), 0.3);  // three steps of 100 ms before the failure
  EXPECT_FALSE(failed.progress.contains("eta_s"));
  const auto succeeding = runner.submit("count", {{"steps", 2}, {"step_ms", 100}});
  EXPECT_EQ(wait_for_state(succeeding, {"succeeded", "failed"}), "succeeded");
  EXPECT_GE(store.job(succeeding)->progress["elapsed_s"].get<double>(), 0.2);
  EXPECT_EQ(store.job(succeeding)->progress["stage"], "done");
}

TEST_F(JobRunnerTest, InvalidRequestsAreRefusedAndNothingIsStored) {
  EXPECT_THROW(runner.submit("count", {{"steps", "many"}}), InvalidJob);
  EXPECT_THROW(runner.submit("count", {{"steps", 1}, {"unsafe", true}}), UnsafeMotion);
  EXPECT_THROW(runner.submit("dance", {{"steps", 1}}), InvalidJob);
  EXPECT_TRUE(store.jobs().empty());
}

TEST_F(JobRunnerTest, HardwareJobsRunOneAtATimeInOrder) {
  const auto first = runner.submit("count", {{"steps", 10}, {"step_ms", 20}});
  const auto second = runner.submit("count", {{"steps", 2}});
  EXPECT_EQ(wait_for_state(first, {"running"}), "running");
  EXPECT_EQ(store.job(second)->state, "queued");
  EXPECT_EQ(runner.queued_hardware_jobs(), std::vector<std::int64_t>{second});
  EXPECT_EQ(wait_for_state(second, {"succeeded"}), "succeeded");
  EXPECT_LE(*store.job(first)->finished_unix_s, *store.job(second)->started_unix_s);
}

TEST_F(JobRunnerTest, OfflineJobsDoNotWaitBehindHardwareJobs) {
  const auto scan = runner.submit("count", {{"steps", 100}, {"step_ms", 20}});
  EXPECT_EQ(wait_for_state(scan, {"running"}), "running");
  const auto reprocess = runner.submit("offline_count", {{"steps", 2}});
  EXPECT_EQ(wait_for_state(reprocess, {"succeeded"}), "succeeded");
  EXPECT_EQ(store.job(scan)->state, "running");
  runner.cancel(scan);
  EXPECT_EQ(wait_for_state(scan, {"cancelled"}), "cancelled");
}

TEST_F(JobRunnerTest, CancelStopsTheDevicesAndEndsTheJob) {
  const auto id = runner.submit("count", {{"steps", 1000}, {"step_ms", 10}});
  EXPECT_EQ(wait_for_state(id, {"running"}), "running");
  runner.cancel(id);
  EXPECT_EQ(wait_for_state(id, {"cancelled"}), "cancelled");
  EXPECT_EQ(counting_job->stops.load(), 1);
  EXPECT_THROW(runner.cancel(id), WrongJobState);
  EXPECT_THROW(runner.cancel(4242), JobNotFound);
}

TEST_F(JobRunnerTest, CancelOfAQueuedJobNeverStartsIt) {
  const auto first = runner.submit("count", {{"steps", 20}, {"step_ms", 10}});
  const auto second = runner.submit("count", {{"steps", 2}});
  runner.cancel(second);
  EXPECT_EQ(store.job(second)->state, "cancelled");
  EXPECT_EQ(wait_for_state(first, {"succeeded"}), "succeeded");
  EXPECT_FALSE(store.job(second)->started_unix_s.has_value());
}

TEST_F(JobRunnerTest, FailureRecordsTheMessage) {
  const auto id = runner.submit("count", {{"steps", 5}, {"fail_at", 2}});
  EXPECT_EQ(wait_for_state(id, {"failed"}), "failed");
  EXPECT_EQ(store.job(id)->error, "robot: link lost during move");
  // A failed hardware job has its devices stopped: something it started may still move.
  EXPECT_EQ(counting_job->stops.load(), 1);
  // The next job works.
  const auto next = runner.submit("count", {{"steps", 2}});
  EXPECT_EQ(wait_for_state(next, {"succeeded"}), "succeeded");
}

TEST_F(JobRunnerTest, WaitsForTheOperatorUntilResumed) {
  const auto id = runner.submit("count", {{"steps", 4}, {"operator_at", 2}});
  EXPECT_EQ(wait_for_state(id, {"waiting_for_operator"}), "waiting_for_operator");
  EXPECT_EQ(store.job(id)->message, "raise the sphere to the upper mount");
  std::this_thread::sleep_for(50ms);
  EXPECT_EQ(store.job(id)->state, "waiting_for_operator");
  EXPECT_TRUE(runner.healthy(5s));
  runner.resume(id);
  EXPECT_EQ(wait_for_state(id, {"succeeded"}), "succeeded");
  EXPECT_THROW(runner.resume(id), WrongJobState);
}

TEST_F(JobRunnerTest, CancelWhileWaitingForTheOperator) {
  const auto id = runner.submit("count", {{"steps", 4}, {"operator_at", 1}});
  EXPECT_EQ(wait_for_state(id, {"waiting_for_operator"}), "waiting_for_operator");
  runner.cancel(id);
  EXPECT_EQ(wait_for_state(id, {"cancelled"}), "cancelled");
}

// Issue 14: SIGTERM mid-scan recorded the job `cancelled` "on request"; PROTOCOL.md says `interrupted`.
TEST_F(JobRunnerTest, StopStopsTheDevicesAndLeavesRunningAndQueuedJobsInterrupted) {
  const auto running = runner.submit("count", {{"steps", 1000}, {"step_ms", 10}});
  const auto queued = runner.submit("count", {{"steps", 2}});
  EXPECT_EQ(wait_for_state(running, {"running"}), "running");
  runner.stop("the daemon was stopped (SIGTERM)");
  EXPECT_EQ(counting_job->stops.load(), 1);  // the robot and the table were stopped
  EXPECT_EQ(store.job(running)->state, "interrupted");
  EXPECT_EQ(store.job(running)->error, "the daemon was stopped (SIGTERM) while the job ran");
  EXPECT_EQ(store.job(queued)->state, "interrupted");
  EXPECT_EQ(store.job(queued)->error, "the daemon was stopped (SIGTERM) before the job started");
  EXPECT_FALSE(store.job(queued)->started_unix_s.has_value());
  EXPECT_FALSE(runner.healthy(5s));
}

// A job that ends in an error because stop() stopped its devices (a move ended short) is interrupted too,
// not failed; so is one waiting for the operator.
TEST_F(JobRunnerTest, StopInterruptsAJobWhoseDevicesItStopped) {
  const auto failing = runner.submit("count", {{"steps", 1000}, {"step_ms", 10}, {"fail_when_stopped", true}});
  const auto offline = runner.submit("offline_count", {{"steps", 4}, {"operator_at", 1}});
  EXPECT_EQ(wait_for_state(failing, {"running"}), "running");
  EXPECT_EQ(wait_for_state(offline, {"waiting_for_operator"}), "waiting_for_operator");
  runner.stop();
  EXPECT_EQ(store.job(failing)->state, "interrupted");
  EXPECT_EQ(store.job(failing)->error, "the daemon was stopped while the job ran");
  EXPECT_EQ(store.job(offline)->state, "interrupted");
}

}  // namespace
}  // namespace scancell::jobs
