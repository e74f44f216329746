mpr_test(mpr_map_core_tests SOURCES status_test.cc file_util_test.cc
         DEPS mpr_map_core)
