# Jobs and their runner, the cell's devices and safety limits, and the cell's job kinds (issue 7).
scancell_add_library(NAME jobs
  SOURCES job_runner.cc job_limits.cc safety_limits.cc cell_devices.cc device_supervisor.cc cell_setup.cc cell_operations.cc
          calibration_jobs.cc scan_jobs.cc job_pictures.cc camera_preview.cc
  DEPENDS base store drivers geometry optics calib scan report
  LIBS nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads)
