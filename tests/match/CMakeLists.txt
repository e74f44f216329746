# (test executables of libmatch targets are added here by their owners)

# Online matcher (helper "matcher").
mpr_test(mpr_match_matcher_tests SOURCES cone_test.cc
         DEPS mpr_match_matcher)
mpr_test(mpr_match_eval_tests SOURCES evaluation_test.cc
         DEPS mpr_match_eval)
