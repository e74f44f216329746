# Tests mirror the libraries: one Catch2 executable per library target, registered with
# catch_discover_tests, plus ctest cases for every tool (tests/tools).
include(Catch)

add_library(mpr_test_main STATIC common/test_main.cc common/test_support.cc)
target_include_directories(mpr_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(mpr_test_main PUBLIC Catch2::Catch2 mpr_map_core)
target_compile_definitions(mpr_test_main PUBLIC
  MPR_DEFAULT_DATASETS_DIR="${MPR_DATASETS_DIR}"
  MPR_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  MPR_BINARY_DIR="${PROJECT_BINARY_DIR}")

# mpr_test(<name> SOURCES ... DEPS ...): one Catch2 executable.
# mpr_test(<name> [CORRUPT_HDF5] SOURCES ... DEPS ...): a Catch2 executable, one ctest per case.
function(mpr_test name)
  cmake_parse_arguments(A "CORRUPT_HDF5" "" "SOURCES;DEPS" ${ARGN})
  mpr_add_executable(NAME ${name} SOURCES ${A_SOURCES} DEPS mpr_test_main ${A_DEPS})
  # Catch2 v2 is one large header that every test source includes: parse it once per target.
  target_precompile_headers(${name} PRIVATE <catch2/catch.hpp>)
  # A case name with ';' is split by CMake into names that match no case, and Catch2 passes
  # when nothing ran: --warn NoTests makes such a ctest case fail instead of passing unseen.
  if(A_CORRUPT_HDF5 AND MPR_CORRUPT_HDF5_ASAN_OPTIONS)
    catch_discover_tests(${name} TEST_PREFIX "${name}:" EXTRA_ARGS --warn NoTests
                         PROPERTIES TIMEOUT 600 ENVIRONMENT "${MPR_CORRUPT_HDF5_ASAN_OPTIONS}")
  else()
    catch_discover_tests(${name} TEST_PREFIX "${name}:" EXTRA_ARGS --warn NoTests
                         PROPERTIES TIMEOUT 600)
  endif()
endfunction()

add_subdirectory(map)
add_subdirectory(match)
if(MPR_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(MPR_PYTHON_FOUND AND TARGET make_match_test_map AND TARGET make_test_map)
  add_subdirectory(python)
endif()
