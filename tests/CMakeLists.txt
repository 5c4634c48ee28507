# Tests, one folder per library, named after what they test. Each GoogleTest case is its own CTest test,
# so `ctest -j` runs them in parallel; tests that need a port ask the kernel for a free one.
add_subdirectory(support)
add_subdirectory(geometry)
add_subdirectory(optics)
add_subdirectory(calib)
add_subdirectory(scan)
add_subdirectory(drivers)
add_subdirectory(api)
add_subdirectory(store)
add_subdirectory(jobs)
add_subdirectory(daemon)
add_subdirectory(simulators)
add_subdirectory(architecture)
