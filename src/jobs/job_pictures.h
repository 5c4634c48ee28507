#pragma once
// The pictures each job writes next to its other files (issue 8): a calibration report, a scan preview and
// a camera frame with its detected stripe, as PNG in the state directory's reports/ folder, listed in the
// job's result under "pictures" ([{"name": "report", "path": "reports/job-12-report.png", "bytes": …}]).
// The numbers come from the job's own data; the drawing is src/report's.
//
// A picture that cannot be made (a full disk, no frame with a stripe) is logged and listed with an
// "error" instead of a path: the calibration or the cloud it illustrates is still good.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "calib/scanner_calibration.h"
#include "calib/scanner_calibration_file.h"
#include "calib/tcp_calibration.h"
#include "calib/turntable_calibration.h"
#include "drivers/camera.h"
#include "optics/stripe_extractor.h"
#include "report/calibration_report_picture.h"
#include "store/cell_store.h"

namespace scancell::jobs {

// A few evenly spaced copies of the frames a job took (at most `capacity`: when full, every other one is
// dropped and the spacing doubles), so that the stripe overlay can show a representative frame without
// keeping them all. Called on the job's thread only.
class FrameSampler {
 public:
  explicit FrameSampler(std::size_t capacity = 8) : capacity_(std::max<std::size_t>(1, capacity)) {}
  void offer(const drivers::Frame& frame);
  void clear();
  std::size_t size() const { return frames_.size(); }

  // The kept frame whose stripe, extracted with `options`, has the most valid points; empty when none was kept.
  struct Best {
    const drivers::Frame* frame = nullptr;
    std::vector<optics::StripePoint> stripe;
  };
  std::optional<Best> best_stripe(const optics::StripeExtractorOptions& options) const;

 private:
  std::size_t capacity_;
  std::size_t stride_ = 1;
  std::uint64_t seen_ = 0;
  std::vector<drivers::Frame> frames_;
};

// Each returns one entry of the result's "pictures" list (see above).
nlohmann::json write_stripe_overlay(const store::CellStore& store, std::int64_t job_id, const FrameSampler& frames,
                                    const optics::StripeExtractorOptions& stripe);

// The report of calibrate_scanner: reprojection residuals per hole (px), per stage position, the depth error
// of the stripe pixels against the block over the image (mm), the calibrated parameters. Plus the overlay.
nlohmann::json scanner_calibration_pictures(const store::CellStore& store, std::int64_t job_id,
                                            const calib::ScannerCalibrationReport& report,
                                            const std::vector<calib::TargetView>& targets,
                                            const std::vector<calib::LaserView>& lasers, double hole_pitch_mm,
                                            const FrameSampler& frames, const optics::StripeExtractorOptions& stripe);

// The report of calibrate_tcp: |base_from_flange·X·p − c| − r per point, per pose, over the image (each
// point projected back through the scanner's camera), X's six parameters with the pose-clustered 1σ.
nlohmann::json tcp_calibration_pictures(const store::CellStore& store, std::int64_t job_id,
                                        const std::vector<calib::TcpObservation>& observations,
                                        const calib::TcpCalibrationReport& report,
                                        const calib::ScannerCalibration& scanner, const FrameSampler& frames,
                                        const optics::StripeExtractorOptions& stripe);

// The numbers of those two reports (the pictures draw them; tests check them against the solvers' own RMS).
report::CalibrationReportData tcp_report_data(std::int64_t job_id,
                                              const std::vector<calib::TcpObservation>& observations,
                                              const calib::TcpCalibrationReport& report,
                                              const calib::ScannerCalibration& scanner);
report::CalibrationReportData turntable_report_data(std::int64_t job_id,
                                                    const std::vector<calib::TurntableObservation>& observations,
                                                    const calib::TurntableCalibrationReport& report,
                                                    const calib::TurntableCalibrationOptions& options,
                                                    const calib::ScannerCalibration& scanner);

// The report of calibrate_turntable: the distance of each point to its sphere turned by the table (the
// joint method's model), per pose, over the image, and the axis.
nlohmann::json turntable_calibration_pictures(const store::CellStore& store, std::int64_t job_id,
                                              const std::vector<calib::TurntableObservation>& observations,
                                              const calib::TurntableCalibrationReport& report,
                                              const calib::TurntableCalibrationOptions& options,
                                              const calib::ScannerCalibration& scanner, const FrameSampler& frames,
                                              const optics::StripeExtractorOptions& stripe);

// A scan's preview (three views, coloured by height) of the cloud file `cloud_path` (relative to the state
// directory) or of `points` when given, plus the overlay when `frames` kept any.
nlohmann::json scan_pictures(const store::CellStore& store, std::int64_t job_id, const std::string& title,
                             const std::string& cloud_path, const std::string& frame_name, const FrameSampler* frames,
                             const optics::StripeExtractorOptions& stripe);

}  // namespace scancell::jobs
