#include "tool/tool_commands.h"

namespace scancell::tool {

// Declared here, defined in the subcommand's own file (e.g. stripe_command.cc).
// (Issues 3 and 4 add their subcommands to this list.)
int run_calibrate_tcp(const std::vector<std::string>& arguments);
int run_calibrate_turntable(const std::vector<std::string>& arguments);
int run_fit_sphere(const std::vector<std::string>& arguments);
int run_reconstruct(const std::vector<std::string>& arguments);
int run_stripe(const std::vector<std::string>& arguments);
int run_calibrate_scanner(const std::vector<std::string>& arguments);
int run_triangulate(const std::vector<std::string>& arguments);
int run_preview(const std::vector<std::string>& arguments);

const std::vector<Command>& commands() {
  static const std::vector<Command> table = {
      {"calibrate-tcp",
       "DATASET.json [--output FILE] [--paper] [--estimate-radius [--radius-prior-sigma-mm S]] "
       "[--sensor-sigma-mm S] [--robot-sigma-mm S] [--fixed-noise] [--max-condition C] "
       "[--max-residual-ratio K]",
       "flange_from_scanner from sphere profiles (exit 1 when the pose set is refused or the residual is K x the "
       "stated noise, default 5: a wrong radius)",
       run_calibrate_tcp},
      {"calibrate-turntable",
       "DATASET.json [--output FILE] [--method joint|two-circle] [--estimate-angle-offsets] "
       "[--angle-offset-sigma-deg S]",
       "base_from_table from sphere scans at several table angles", run_calibrate_turntable},
      {"fit-sphere", "CLOUD.(ply|xyz) [--radius-mm R] [--output FILE]", "geometric sphere fit of a point cloud",
       run_fit_sphere},
      {"preview",
       "CLOUD.(ply|xyz) --output PICTURE.png [--title T] [--frame NAME] "
       "[--sphere-center X,Y,Z --sphere-radius-mm R]",
       "the scan preview picture of a cloud (three views), by height or by distance to a sphere", run_preview},
      {"reconstruct",
       "RECORDING.(json|jsonl) --tcp FILE [--turntable FILE] [--scanner FILE] --output CLOUD.(ply|xyz|pcd) "
       "[--frame base|table] "
       "[--time-offset-s T] [--max-pose-gap-s G]",
       "recorded profiles (scanner-frame points, or stripe pixels with --scanner) + calibration -> cloud (eq. 15)",
       run_reconstruct},
      {"stripe",
       "IMAGE [--output FILE] [--format csv|json] [--per-column] [--roi x,y,w,h] [--window PX] "
       "[--min-height DN] [--mono16-scale S] [--all]",
       "an image -> its sub-pixel laser stripe points", run_stripe},
      {"calibrate-scanner", "DATASET.json [--output FILE] [--model dlt|opencv]",
       "hole-block and laser images at stage positions (or chessboard poses) -> scanner-calibration file",
       run_calibrate_scanner},
      {"triangulate", "STRIPE_POINTS.(csv|json) --calibration FILE [--output FILE] [--format csv|json]",
       "stripe points + scanner calibration -> scanner-frame points (mm)", run_triangulate},
  };
  return table;
}

}  // namespace scancell::tool
