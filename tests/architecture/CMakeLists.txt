find_program(SCANCELL_PYTHON3 NAMES python3 REQUIRED)
add_test(NAME architecture.include_direction
         COMMAND ${SCANCELL_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/check_include_direction.py ${PROJECT_SOURCE_DIR})
