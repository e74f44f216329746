# libmatch tests, one folder per library target (libmatch/src/<module>).
mpr_test(mpr_match_descriptors_tests
         SOURCES descriptors/descriptor_test.cc descriptors/gist_test.cc descriptors/ldb_test.cc
                 descriptors/parallel_test.cc descriptors/orb_bow_test.cc
                 descriptors/vocabulary_test.cc descriptors/bow_index_test.cc
                 descriptors/json_params_test.cc
         DEPS mpr_match_descriptors opencv_imgcodecs exiv2lib)
# The CNN tests generate models with /usr/bin/python3 + onnx (cnn/make_tiny_cnn.py, and the
# converter and numpy reference in libmatch/src/cnn/networks/).
mpr_test(mpr_match_cnn_tests SOURCES cnn/cnn_test.cc cnn/cnn_network_test.cc DEPS mpr_match_cnn opencv_imgproc)
# Online matcher: cone vs the dense formula, matcher, trimmed / merged maps through the matcher.
mpr_test(mpr_match_matcher_tests
         SOURCES matcher/cone_test.cc matcher/matcher_test.cc matcher/map_ops_match_test.cc
                 matcher/quantized_view_test.cc matcher/calibration_test.cc
                 matcher/synthetic_map.cc ../map/ops/ops_test_maps.cc
         DEPS mpr_match_matcher mpr_map_writer mpr_map_ops opencv_imgcodecs)
# Matchers sharing one MapView in threads equal serial runs. Its own executable so that
# .ci/sanitize.sh can run it alone under ThreadSanitizer.
mpr_test(mpr_match_concurrency_tests SOURCES matcher/concurrency_test.cc matcher/synthetic_map.cc
         DEPS mpr_match_matcher)
# The live loop (frames from a source, a stop request between two frames).
mpr_test(mpr_match_live_tests SOURCES live/live_matching_test.cc matcher/synthetic_map.cc
         DEPS mpr_match_live mpr_match_matcher)
# Evaluation: metrics, query streams, descriptor and matcher evaluation on real data.
mpr_test(mpr_match_eval_tests
         SOURCES eval/evaluation_test.cc eval/query_stream_test.cc eval/descriptor_eval_test.cc
                 eval/eval_datasets_test.cc eval/matcher_eval_test.cc
         DEPS mpr_match_eval mpr_match_build opencv_imgcodecs)
mpr_test(mpr_match_tune_tests SOURCES tune/genetic_test.cc tune/tuning_test.cc
                                     tune/tune_eval_consistency_test.cc matcher/synthetic_map.cc
         DEPS mpr_match_tune mpr_map_writer)
mpr_test(mpr_match_build_tests SOURCES build/map_builder_test.cc ../map/reader/map_test_compare.cc
         DEPS mpr_match_build mpr_map_reader opencv_imgcodecs opencv_imgproc)
# Ungated-search graphs: graph vs exhaustive search (synthetic and real data), stored graph
# round trip, corrupt graphs, the matcher's search paths.
mpr_test(mpr_match_ann_tests SOURCES ann/hnsw_index_test.cc
         DEPS mpr_match_ann mpr_match_matcher mpr_match_build mpr_map_writer mpr_map_reader)
