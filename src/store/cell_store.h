#pragma once
// The daemon's records in its state directory: an SQLite database (jobs, calibrations, cloud metadata) and
// the files next to it (clouds/, recordings/, reports/). Every change is one transaction, so a daemon killed
// at any moment restarts with every record intact; at start-up jobs that were queued or running are marked
// `interrupted` (their partial data stays readable).
//
// Thread-safe: one connection, serialised by a mutex (the store is far from the hot path).

#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace scancell::store {

class Database;

struct JobRecord {
  std::int64_t id = 0;
  std::string kind;             // calibrate_scanner, calibrate_tcp, calibrate_turntable, validate, scan, reprocess
  std::string state;            // queued, running, waiting_for_operator, succeeded, failed, cancelled, interrupted
  nlohmann::json request;       // the job's parameters as submitted
  nlohmann::json progress;      // {fraction, stage, eta_s, ...}
  nlohmann::json result;        // what the job produced (ids of calibrations and clouds, figures)
  std::string error;            // why it failed, empty otherwise
  std::string message;          // for waiting_for_operator: what the operator must do
  nlohmann::json calibrations;  // the calibration ids the job used, by kind
  double created_unix_s = 0.0;
  std::optional<double> started_unix_s;
  std::optional<double> finished_unix_s;
};

struct CalibrationRecord {
  std::int64_t id = 0;
  std::string kind;     // scanner, tcp, turntable, time_offset
  int version = 0;      // 1, 2, … per kind
  bool active = false;  // the one new jobs use; a new calibration becomes active only when asked
  std::optional<std::int64_t> job_id;
  nlohmann::json data;  // the calibration itself (parameters, residuals, uncertainty, provenance)
  double created_unix_s = 0.0;
};

struct CloudRecord {
  std::int64_t id = 0;
  std::optional<std::int64_t> job_id;
  std::string path;    // relative to the state directory
  std::string format;  // ply, pcd, xyz
  std::string frame;   // base or table
  std::int64_t point_count = 0;
  std::int64_t size_bytes = 0;
  bool complete = false;  // false while written, and for a job that was interrupted
  std::string crc32_hex;  // CRC-32 (zlib) of the whole file once complete, 8 hex digits
  double created_unix_s = 0.0;
};

class CellStore {
 public:
  // Opens or creates `state_directory` and its database; upgrades the schema. Throws DatabaseError or
  // std::filesystem::filesystem_error with the path on failure.
  explicit CellStore(const std::filesystem::path& state_directory);
  ~CellStore();
  CellStore(const CellStore&) = delete;
  CellStore& operator=(const CellStore&) = delete;

  const std::filesystem::path& state_directory() const { return state_directory_; }
  std::filesystem::path clouds_directory() const { return state_directory_ / "clouds"; }
  std::filesystem::path recordings_directory() const { return state_directory_ / "recordings"; }
  std::filesystem::path reports_directory() const { return state_directory_ / "reports"; }

  // Jobs that were queued, running or waiting when the daemon last stopped become `interrupted`, and their
  // clouds stay incomplete, each record's point_count and size_bytes recounted from its PLY file (a killed
  // job wrote points after its record's last update). Returns the ids. Call once at start-up.
  std::vector<std::int64_t> interrupt_unfinished_jobs();

  std::int64_t create_job(const std::string& kind, const nlohmann::json& request,
                          const nlohmann::json& calibrations = nlohmann::json::object());
  void set_job_state(std::int64_t id, const std::string& state, const std::string& error = {},
                     const std::string& message = {});
  void set_job_progress(std::int64_t id, const nlohmann::json& progress);
  void set_job_result(std::int64_t id, const nlohmann::json& result);
  std::optional<JobRecord> job(std::int64_t id) const;
  // Newest first; `state` empty = all.
  std::vector<JobRecord> jobs(const std::string& state = {}, int limit = 100) const;

  std::int64_t add_calibration(const std::string& kind, const nlohmann::json& data,
                               std::optional<std::int64_t> job_id = std::nullopt);
  // Makes `id` the active calibration of its kind (and no other of that kind). Throws std::out_of_range.
  void activate_calibration(std::int64_t id);
  std::optional<CalibrationRecord> calibration(std::int64_t id) const;
  std::optional<CalibrationRecord> active_calibration(const std::string& kind) const;
  std::vector<CalibrationRecord> calibrations(const std::string& kind = {}) const;

  // A complete cloud must carry its crc32_hex (8 lower-case hex digits): std::invalid_argument otherwise.
  std::int64_t add_cloud(const CloudRecord& cloud);
  void update_cloud(std::int64_t id, std::int64_t point_count, std::int64_t size_bytes, bool complete,
                    const std::string& crc32_hex = {});
  std::optional<CloudRecord> cloud(std::int64_t id) const;
  std::vector<CloudRecord> clouds(std::optional<std::int64_t> job_id = std::nullopt) const;

 private:
  void migrate();

  std::filesystem::path state_directory_;
  std::unique_ptr<Database> database_;
  mutable std::mutex mutex_;
};

nlohmann::json to_json(const JobRecord& job);
nlohmann::json to_json(const CalibrationRecord& calibration, bool with_data = true);
nlohmann::json to_json(const CloudRecord& cloud);

}  // namespace scancell::store
