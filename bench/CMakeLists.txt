# Benchmarks (Google Benchmark). Each one runs its baseline in the same binary, so a figure always comes
# with what it is compared against; bench/RESULTS.md records the figures and the commands.
function(scancell_add_benchmark)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;LIBS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LIBS} benchmark::benchmark benchmark::benchmark_main)
  scancell_set_warnings(${ARG_NAME})
endfunction()

scancell_add_benchmark(NAME geometry_bench SOURCES geometry_bench.cc LIBS scancell::geometry)
scancell_add_benchmark(NAME tcp_calibration_bench SOURCES tcp_calibration_bench.cc LIBS scancell::calib)
scancell_add_benchmark(NAME stripe_bench SOURCES stripe_bench.cc LIBS scancell::optics opencv_core)
target_include_directories(stripe_bench PRIVATE "${PROJECT_SOURCE_DIR}/tests/optics")  # synthetic_stripe.h
scancell_add_benchmark(NAME simulators_bench SOURCES simulators_bench.cc LIBS scancell::simulators)
