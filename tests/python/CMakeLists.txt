# The Python module's tests, run with the system interpreter against <build>/python.
find_program(MPR_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
add_test(NAME python:mpr_module
         COMMAND ${MPR_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/mpr_module_test.py
                 $<TARGET_FILE:make_match_test_map> $<TARGET_FILE:make_test_map> ${PROJECT_SOURCE_DIR})
set_tests_properties(python:mpr_module PROPERTIES TIMEOUT 600
  ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python")
