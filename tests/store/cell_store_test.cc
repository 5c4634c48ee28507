#include "store/cell_store.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>
#include <filesystem>
#include <fstream>

#include "scan/streaming_ply_writer.h"
#include "store/sqlite_database.h"
#include "support/temp_directory.h"

namespace scancell::store {
namespace {

using Json = nlohmann::json;

CloudRecord cloud_record(std::optional<std::int64_t> job_id, const std::string& path, const std::string& frame) {
  CloudRecord cloud;
  cloud.job_id = job_id;
  cloud.path = path;
  cloud.format = "ply";
  cloud.frame = frame;
  return cloud;
}

TEST(CellStore, JobLifecycleIsRecorded) {
  testing::TempDirectory directory;
  CellStore store(directory.path());
  const auto id = store.create_job("scan", {{"table_angles_deg", {0, 120, 240}}}, {{"tcp", 3}});
  EXPECT_EQ(store.job(id)->state, "queued");
  store.set_job_state(id, "running");
  store.set_job_progress(id, {{"fraction", 0.5}, {"stage", "pass 2 of 4"}});
  store.set_job_result(id, {{"cloud_id", 1}});
  store.set_job_state(id, "succeeded");
  const JobRecord job = *store.job(id);
  EXPECT_EQ(job.state, "succeeded");
  EXPECT_EQ(job.request["table_angles_deg"][1], 120);
  EXPECT_EQ(job.progress["stage"], "pass 2 of 4");
  EXPECT_EQ(job.calibrations["tcp"], 3);
  ASSERT_TRUE(job.started_unix_s && job.finished_unix_s);
  EXPECT_LE(*job.started_unix_s, *job.finished_unix_s);
  EXPECT_FALSE(to_json(job).contains("error"));  // absent, not null
  EXPECT_THROW(store.set_job_state(999, "running"), std::out_of_range);
}

TEST(CellStore, UnfinishedJobsBecomeInterruptedOnReopen) {
  testing::TempDirectory directory;
  std::int64_t running = 0, done = 0, cloud = 0;
  {
    CellStore store(directory.path());
    running = store.create_job("scan", Json::object());
    store.set_job_state(running, "running");
    done = store.create_job("validate", Json::object());
    store.set_job_state(done, "succeeded");
    cloud = store.add_cloud(cloud_record(running, "clouds/1.ply", "base"));
  }
  CellStore reopened(directory.path());
  const auto interrupted = reopened.interrupt_unfinished_jobs();
  ASSERT_EQ(interrupted.size(), 1u);
  EXPECT_EQ(interrupted[0], running);
  EXPECT_EQ(reopened.job(running)->state, "interrupted");
  EXPECT_EQ(reopened.job(done)->state, "succeeded");
  EXPECT_FALSE(reopened.cloud(cloud)->complete);
}

TEST(CellStore, RecordsSurviveAProcessKilledMidWrite) {
  testing::TempDirectory directory;
  { CellStore store(directory.path()); }
  const pid_t child = ::fork();
  if (child == 0) {
    CellStore store(directory.path());
    for (int i = 0;; ++i) store.create_job("scan", {{"i", i}});  // until killed
  }
  ::usleep(300000);
  ::kill(child, SIGKILL);
  ::waitpid(child, nullptr, 0);
  CellStore store(directory.path());
  const auto jobs = store.jobs("", 100000);
  ASSERT_FALSE(jobs.empty());
  // Every record that is there is whole, and the ids have no holes: each insert committed or did not.
  for (std::size_t i = 0; i < jobs.size(); ++i) {
    EXPECT_EQ(jobs[i].request["i"], static_cast<int>(jobs.size() - 1 - i));
  }
}

TEST(CellStore, CalibrationsAreVersionedAndActivatedOnlyWhenAsked) {
  testing::TempDirectory directory;
  CellStore store(directory.path());
  const auto first = store.add_calibration("tcp", {{"translation_mm", {527, 11, 420}}});
  const auto second = store.add_calibration("tcp", {{"translation_mm", {527.2, 11.7, 420.6}}});
  const auto scanner = store.add_calibration("scanner", {{"fx", 3293.8}});
  EXPECT_EQ(store.calibration(first)->version, 1);
  EXPECT_EQ(store.calibration(second)->version, 2);
  EXPECT_EQ(store.calibration(scanner)->version, 1);
  EXPECT_FALSE(store.active_calibration("tcp"));
  store.activate_calibration(first);
  store.activate_calibration(scanner);
  EXPECT_EQ(store.active_calibration("tcp")->id, first);
  store.activate_calibration(second);
  EXPECT_EQ(store.active_calibration("tcp")->id, second);
  EXPECT_FALSE(store.calibration(first)->active);
  EXPECT_EQ(store.active_calibration("scanner")->id, scanner);  // other kinds untouched
  EXPECT_THROW(store.activate_calibration(12345), std::out_of_range);
  EXPECT_EQ(store.calibrations("tcp").size(), 2u);
  EXPECT_EQ(store.calibrations().size(), 3u);
}

TEST(CellStore, CloudsListByJob) {
  testing::TempDirectory directory;
  CellStore store(directory.path());
  const auto job = store.create_job("scan", Json::object());
  const auto id = store.add_cloud(cloud_record(job, "clouds/a.ply", "base"));
  store.update_cloud(id, 1000, 15000, true, "0123abcd");
  store.add_cloud(cloud_record(std::nullopt, "clouds/b.ply", "table"));
  EXPECT_EQ(store.clouds().size(), 2u);
  ASSERT_EQ(store.clouds(job).size(), 1u);
  EXPECT_EQ(store.clouds(job)[0].point_count, 1000);
  EXPECT_TRUE(store.cloud(id)->complete);
}

// Issue 14: a validate job's complete cloud had no crc32 (add_cloud dropped it). Every complete cloud has one.
TEST(CellStore, EveryCompleteCloudCarriesItsCrc32) {
  testing::TempDirectory directory;
  CellStore store(directory.path());
  CloudRecord whole = cloud_record(std::nullopt, "clouds/whole.ply", "base");
  whole.complete = true;
  whole.point_count = 10;
  whole.crc32_hex = "89abcdef";
  const auto id = store.add_cloud(whole);
  EXPECT_EQ(store.cloud(id)->crc32_hex, "89abcdef");
  EXPECT_EQ(to_json(*store.cloud(id)).value("crc32", ""), "89abcdef");
  whole.crc32_hex.clear();
  EXPECT_THROW(store.add_cloud(whole), std::invalid_argument);
  whole.crc32_hex = "not hex!";
  EXPECT_THROW(store.add_cloud(whole), std::invalid_argument);
  const auto partial = store.add_cloud(cloud_record(std::nullopt, "clouds/partial.ply", "base"));
  EXPECT_THROW(store.update_cloud(partial, 5, 60, true), std::invalid_argument);
  EXPECT_FALSE(store.cloud(partial)->complete);  // nothing changed
  store.update_cloud(partial, 5, 60, false);     // an incomplete one needs none
}

// Issue 14: a killed scan's record counted 263 571 points where its file held 329 107. At start-up the
// record takes what the file's header counts (the whole points in it), whatever was last recorded.
TEST(CellStore, InterruptedCloudsAreRecountedFromTheirFiles) {
  testing::TempDirectory directory;
  std::int64_t job = 0, cloud = 0;
  {
    CellStore store(directory.path());
    job = store.create_job("scan", Json::object());
    store.set_job_state(job, "running");
    cloud = store.add_cloud(cloud_record(job, "clouds/job-1.ply", "base"));
    store.update_cloud(cloud, 100, 0, false);  // the record's last update
  }
  // The scan's process writes on and is killed: 2 500 points added, 2 000 flushed (the header counts them),
  // the rest in memory, lost.
  const std::string path = (directory.path() / "clouds" / "job-1.ply").string();
  const pid_t child = ::fork();
  if (child == 0) {
    scan::StreamingPlyWriter writer(path, 1000);
    for (int i = 0; i < 2500; ++i) writer.add(geometry::Vector3(i, 2.0 * i, 3.0));
    ::raise(SIGKILL);
  }
  ::waitpid(child, nullptr, 0);
  const auto on_disk = scan::StreamingPlyWriter::read_content(path);
  ASSERT_TRUE(on_disk);
  EXPECT_EQ(on_disk->point_count, 2000);
  CellStore store(directory.path());
  EXPECT_EQ(store.cloud(cloud)->point_count, 100);
  EXPECT_EQ(store.interrupt_unfinished_jobs(), std::vector<std::int64_t>{job});
  const CloudRecord record = *store.cloud(cloud);
  EXPECT_FALSE(record.complete);
  EXPECT_EQ(record.point_count, 2000);
  EXPECT_EQ(record.size_bytes, static_cast<std::int64_t>(std::filesystem::file_size(path)));
  EXPECT_EQ(store.job(job)->state, "interrupted");
}

// A file the writer did not write (or that is gone) leaves the record as it was.
TEST(CellStore, RecountLeavesForeignOrMissingFilesAlone) {
  testing::TempDirectory directory;
  std::int64_t job = 0, missing = 0, foreign = 0;
  {
    CellStore store(directory.path());
    job = store.create_job("scan", Json::object());
    store.set_job_state(job, "running");
    missing = store.add_cloud(cloud_record(job, "clouds/missing.ply", "base"));
    foreign = store.add_cloud(cloud_record(job, "clouds/foreign.ply", "base"));
    store.update_cloud(missing, 7, 0, false);
    store.update_cloud(foreign, 9, 0, false);
    std::ofstream(directory.path() / "clouds" / "foreign.ply")
        << "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n";
  }
  CellStore store(directory.path());
  store.interrupt_unfinished_jobs();
  EXPECT_EQ(store.cloud(missing)->point_count, 7);
  EXPECT_EQ(store.cloud(foreign)->point_count, 9);
}

TEST(CellStore, RefusesADatabaseFromTheFuture) {
  testing::TempDirectory directory;
  { CellStore store(directory.path()); }
  {
    Database database((directory / "scancell.db").string());
    database.execute("PRAGMA user_version = 99");
  }
  EXPECT_THROW(CellStore store(directory.path()), DatabaseError);
}

}  // namespace
}  // namespace scancell::store
