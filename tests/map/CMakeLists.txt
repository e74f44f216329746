# libmap tests, one folder per library target (libmap/src/<module>).
mpr_test(mpr_map_core_tests
         SOURCES core/status_test.cc core/file_util_test.cc core/geodesy_test.cc core/channel_storage_test.cc
                 core/grid_index_test.cc core/revisits_test.cc core/text_format_test.cc core/enum_names_test.cc
                 core/rows_digest_test.cc
         DEPS mpr_map_core)
mpr_test(mpr_map_import_tests SOURCES import/import_test.cc import/gnss_log_test.cc
                                      import/exif_test.cc import/derived_appearance_test.cc
                                      import/video_import_test.cc import/locale_test.cc
         DEPS mpr_map_import opencv_core opencv_imgcodecs opencv_imgproc opencv_videoio exiv2lib)
mpr_test(mpr_map_ops_tests SOURCES ops/map_ops_test.cc ops/ops_test_maps.cc
         DEPS mpr_map_ops)
# Map file format (reader and writer): round trips, schema conformance, upgrades, corruption;
# raw HDF5 is used by the tests themselves to build old-layout and damaged files.
# map_info_test also checks that libmap's vocabulary fingerprint equals libmatch's.
mpr_test(mpr_map_io_tests CORRUPT_HDF5
         SOURCES reader/map_io_test.cc reader/map_schema_test.cc reader/map_upgrade_test.cc
                 reader/map_info_test.cc reader/map_test_util.cc reader/map_test_compare.cc
         DEPS mpr_map_reader mpr_map_writer mpr_map_ops mpr_hdf5 mpr_match_descriptors)
if(MPR_BUILD_TOOLS)
  # Test-only map writers for the tool tests (not installed): mapmerge / maptrim maps, and
  # synthetic maps for the mapinfo tests.
  mpr_add_executable(NAME make_ops_test_map SOURCES ops/make_ops_test_map.cc ops/ops_test_maps.cc
                     DEPS mpr_map_ops CLI11::CLI11)
  target_include_directories(make_ops_test_map PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
  mpr_add_executable(NAME make_test_map SOURCES reader/make_test_map.cc reader/map_test_util.cc
                     DEPS mpr_map_writer CLI11::CLI11)
  target_include_directories(make_test_map PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
endif()
# Map signatures (map_sign) and source-path stripping (map_ops).
mpr_test(mpr_map_sign_tests SOURCES sign/map_signature_test.cc
         DEPS mpr_map_sign mpr_map_reader mpr_map_ops OpenSSL::Crypto)
