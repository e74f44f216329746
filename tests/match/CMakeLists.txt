# (test executables of libmatch targets are added here by their owners)

# Online matcher (helper "matcher").
mpr_test(mpr_match_matcher_tests SOURCES cone_test.cc matcher_test.cc
         DEPS mpr_match_matcher mpr_map_writer opencv_imgcodecs)
mpr_test(mpr_match_eval_tests SOURCES evaluation_test.cc query_stream_test.cc descriptor_eval_test.cc
         DEPS mpr_match_eval opencv_imgcodecs)

# Descriptors (helpers "gistldb" and "bow").
mpr_test(mpr_match_descriptors_tests
         SOURCES descriptor_test.cc gist_test.cc ldb_test.cc parallel_test.cc
                 orb_bow_test.cc vocabulary_test.cc bow_index_test.cc
         DEPS mpr_match_descriptors opencv_imgcodecs)

# Map building (lead).
mpr_test(mpr_match_build_tests SOURCES map_builder_test.cc
         DEPS mpr_match_build mpr_map_reader opencv_imgcodecs opencv_imgproc)

# CNN descriptor (helper "bow"); the test generates its model with /usr/bin/python3 + onnx.
mpr_test(mpr_match_cnn_tests SOURCES cnn_test.cc DEPS mpr_match_cnn)

# Tuning (helper "tune").
mpr_test(mpr_match_tune_tests SOURCES genetic_test.cc tuning_test.cc
         DEPS mpr_match_tune mpr_map_writer)
# map_ops (helper "mapops"): trimmed / merged maps still match queries through the matcher.
mpr_test(mpr_map_ops_match_tests SOURCES map_ops_match_test.cc ../map/ops_test_maps.cc
         DEPS mpr_map_ops mpr_match_matcher)
# Concurrency (helper "reliability"): matchers sharing one MapView in threads equal serial runs.
mpr_test(mpr_match_concurrency_tests SOURCES concurrency_test.cc DEPS mpr_match_matcher)
# Matcher evaluation on real data (helper "mateval").
mpr_test(mpr_match_matcher_eval_tests SOURCES matcher_eval_test.cc
         DEPS mpr_match_eval mpr_match_build)
