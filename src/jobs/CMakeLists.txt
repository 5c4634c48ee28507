scancell_add_library(NAME jobs
  SOURCES job_runner.cc safety_limits.cc cell_devices.cc device_supervisor.cc
  DEPENDS store drivers geometry
  LIBS nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads)
