mpr_test(mpr_map_core_tests SOURCES status_test.cc file_util_test.cc geodesy_test.cc grid_index_test.cc
         DEPS mpr_map_core)
mpr_test(mpr_map_import_tests SOURCES import_test.cc
         DEPS mpr_map_import opencv_core opencv_imgcodecs)
mpr_test(mpr_map_ops_tests SOURCES map_ops_test.cc ops_test_maps.cc
         DEPS mpr_map_ops)
# Map file format (mapio): round trips, schema conformance, upgrades, corruption; raw HDF5 is
# used by the tests themselves to build old-layout and damaged files.
# map_info_test also checks that libmap's vocabulary fingerprint equals libmatch's.
mpr_test(mpr_map_io_tests CORRUPT_HDF5 SOURCES map_io_test.cc map_schema_test.cc map_upgrade_test.cc
         map_info_test.cc map_test_util.cc map_test_compare.cc
         DEPS mpr_map_reader mpr_map_writer mpr_map_ops mpr_hdf5 mpr_match_descriptors)
# Test-only map writer for the mapmerge / maptrim tool tests (not installed).
if(MPR_BUILD_TOOLS)
  mpr_add_executable(NAME make_ops_test_map SOURCES make_ops_test_map.cc ops_test_maps.cc
                     DEPS mpr_map_ops CLI11::CLI11)
  target_include_directories(make_ops_test_map PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
endif()
if(MPR_BUILD_TOOLS)
  # Synthetic maps for the mapinfo tool tests (tests/tools/mapinfo_test.sh). Not installed.
  mpr_add_executable(NAME make_test_map SOURCES make_test_map.cc map_test_util.cc
                     DEPS mpr_map_writer CLI11::CLI11)
endif()
