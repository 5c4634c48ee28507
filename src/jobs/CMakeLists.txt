scancell_add_library(NAME jobs
  SOURCES job_runner.cc
  DEPENDS store
  LIBS nlohmann_json::nlohmann_json spdlog::spdlog Threads::Threads)
