find_program(SCANCELL_PYTHON3 NAMES python3 REQUIRED)
add_test(NAME architecture.include_direction
         COMMAND ${SCANCELL_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_include_direction.py ${PROJECT_SOURCE_DIR})

# The layout of every C++ source is .clang-format's (issue 17): scripts/check_format.sh --fix lays it out.
find_program(SCANCELL_CLANG_FORMAT NAMES clang-format-14 clang-format)
if(SCANCELL_CLANG_FORMAT)
  add_test(NAME architecture.clang_format COMMAND ${PROJECT_SOURCE_DIR}/scripts/check_format.sh)
else()
  message(WARNING "clang-format not found: the format check is left out (scripts/setup.sh installs it)")
endif()
