# libFuzzer targets (SCANCELL_FUZZ=ON, clang), and in every other build the replay of saved inputs through the
# same harness. fuzz/README.md: how to run them and the recorded runs.
if(NOT SCANCELL_FUZZ)
  scancell_add_executable(NAME request_path_replay LAYER daemon
    SOURCES request_path_fuzzer.cc replay_main.cc
    DEPENDS daemon api jobs store drivers simulators
    LIBS spdlog::spdlog)
  target_compile_definitions(request_path_replay PRIVATE SCANCELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(SCANCELL_BUILD_TESTS)
    # Every seed and every input a fuzz run found slow, at the daemon's own speed: no line over 100 ms of CPU.
    add_test(NAME fuzz.replay_saved_inputs
             COMMAND request_path_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus ${CMAKE_CURRENT_SOURCE_DIR}/crashes)
    set_tests_properties(fuzz.replay_saved_inputs PROPERTIES TIMEOUT 600 LABELS "cpp_unit")
  endif()
  # The HTTP server's request parsing (src/web), its seeds and saved inputs replayed the same way. It compiles
  # the rules' one source file itself (no dependency beyond Beast), so the sanitizer build of the fuzzer needs
  # no other library of the tree.
  scancell_add_executable(NAME http_request_replay LAYER web
    SOURCES http_request_fuzzer.cc ${PROJECT_SOURCE_DIR}/src/web/http_rules.cc
    LIBS scancell_asio)
  target_include_directories(http_request_replay PRIVATE ${PROJECT_SOURCE_DIR}/src)
  target_compile_definitions(http_request_replay PRIVATE SCANCELL_HTTP_REPLAY_MAIN)
  if(SCANCELL_BUILD_TESTS)
    add_test(NAME fuzz.http_replay_saved_inputs
             COMMAND http_request_replay ${CMAKE_CURRENT_SOURCE_DIR}/http_corpus)
    set_tests_properties(fuzz.http_replay_saved_inputs PROPERTIES TIMEOUT 120 LABELS "cpp_unit")
  endif()
  # The PLY reader (src/base/ply_file), its seeds and saved inputs replayed the same way.
  scancell_add_executable(NAME ply_file_replay LAYER tool
    SOURCES ply_file_fuzzer.cc
    DEPENDS base)
  target_compile_definitions(ply_file_replay PRIVATE SCANCELL_PLY_REPLAY_MAIN)
  if(SCANCELL_BUILD_TESTS)
    add_test(NAME fuzz.ply_replay_saved_inputs COMMAND ply_file_replay ${CMAKE_CURRENT_SOURCE_DIR}/ply_corpus)
    set_tests_properties(fuzz.ply_replay_saved_inputs PROPERTIES TIMEOUT 120 LABELS "cpp_unit")
  endif()
  return()
endif()

scancell_add_executable(NAME request_path_fuzzer LAYER daemon
  SOURCES request_path_fuzzer.cc
  DEPENDS daemon api jobs store drivers simulators
  LIBS spdlog::spdlog)
target_compile_definitions(request_path_fuzzer PRIVATE SCANCELL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Only the fuzzer links libFuzzer's main; every other target has its coverage hooks (-fsanitize=fuzzer-no-link).
target_link_options(request_path_fuzzer PRIVATE -fsanitize=fuzzer)

scancell_add_executable(NAME http_request_fuzzer LAYER web
  SOURCES http_request_fuzzer.cc ${PROJECT_SOURCE_DIR}/src/web/http_rules.cc
  LIBS scancell_asio)
target_include_directories(http_request_fuzzer PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_options(http_request_fuzzer PRIVATE -fsanitize=fuzzer)

scancell_add_executable(NAME ply_file_fuzzer LAYER tool
  SOURCES ply_file_fuzzer.cc
  DEPENDS base)
target_link_options(ply_file_fuzzer PRIVATE -fsanitize=fuzzer)

if(SCANCELL_BUILD_TESTS)
  add_test(NAME fuzz.ply_file_short
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh $<TARGET_FILE:ply_file_fuzzer> 30
                   --corpus ${CMAKE_CURRENT_SOURCE_DIR}/ply_corpus)
  set_tests_properties(fuzz.ply_file_short PROPERTIES TIMEOUT 600 LABELS "fuzz")
  add_test(NAME fuzz.http_request_short
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh $<TARGET_FILE:http_request_fuzzer> 60
                   --corpus ${CMAKE_CURRENT_SOURCE_DIR}/http_corpus)
  set_tests_properties(fuzz.http_request_short PROPERTIES TIMEOUT 600 LABELS "fuzz")
  # The short run of the test suite: 60 s from the seed corpus, new inputs in a temporary directory.
  add_test(NAME fuzz.request_path_short
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh $<TARGET_FILE:request_path_fuzzer> 60)
  set_tests_properties(fuzz.request_path_short PROPERTIES TIMEOUT 600 LABELS "fuzz")
endif()
