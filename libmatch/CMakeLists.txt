# libmatch: descriptors, the online matcher, evaluation, map building and tuning.
# Layering (each line depends only on those above it, and on libmap):
#   match_descriptors  descriptor interface + GIST, LDB, ORB bag of words   (map_core)
#   match_cnn          CNN activations through OpenCV DNN (optional)        (descriptors)
#   match_matcher      read-only map view + online matcher                  (descriptors, map_reader)
#   match_eval         metrics, PR curves, pictures                         (matcher, map_import)
#   match_tune         GA weight search, sweeps, parameter files, plots     (eval, map_writer)
#   match_build        mapbuild / mapvocab pipelines                        (descriptors, map_import, map_writer)
# The on-device matcher links neither the map writer nor the DNN module.
set(MATCH_ROOT ${CMAKE_CURRENT_SOURCE_DIR})

mpr_add_library(NAME mpr_match_descriptors ALIAS match_descriptors INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/descriptor.cc src/preprocess.cc src/gist.cc src/ldb.cc src/distance.cc
          src/orb_bow.cc src/vocabulary.cc src/bow_index.cc src/parallel.cc
  PUBLIC_DEPS mpr_map_core opencv_core opencv_imgproc
  PRIVATE_DEPS opencv_features2d opencv_imgcodecs Threads::Threads OpenSSL::Crypto fftw3f)

# Only the map builder and tools that ask for it link the DNN module; the matcher does not.
mpr_add_library(NAME mpr_match_cnn ALIAS match_cnn INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/cnn.cc
  PUBLIC_DEPS mpr_match_descriptors
  PRIVATE_DEPS opencv_dnn)

mpr_add_library(NAME mpr_match_matcher ALIAS match_matcher INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/map_view.cc src/matcher.cc src/cone.cc
  PUBLIC_DEPS mpr_match_descriptors mpr_map_reader)

mpr_add_library(NAME mpr_match_eval ALIAS match_eval INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/evaluation.cc src/plots.cc src/query_stream.cc src/descriptor_eval.cc
          src/matcher_eval.cc
  PUBLIC_DEPS mpr_match_matcher mpr_map_import
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs)

# Tuning (genetic weight search, sweeps, threshold) and parameter files.
mpr_add_library(NAME mpr_match_tune ALIAS match_tune INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/genetic.cc src/tuning.cc src/params_file.cc src/tune_plots.cc src/tune_job.cc
  PUBLIC_DEPS mpr_match_eval
  PRIVATE_DEPS mpr_map_writer opencv_imgproc opencv_imgcodecs Threads::Threads)

mpr_add_library(NAME mpr_match_build ALIAS match_build INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/map_builder.cc
  PUBLIC_DEPS mpr_match_descriptors mpr_match_cnn mpr_map_import mpr_map_writer mpr_map_reader
  PRIVATE_DEPS opencv_imgcodecs Threads::Threads)
target_compile_definitions(mpr_match_build PRIVATE MPR_VERSION="${PROJECT_VERSION}")

add_library(mpr_match INTERFACE)
add_library(mpr::match ALIAS mpr_match)
set_target_properties(mpr_match PROPERTIES EXPORT_NAME match)
target_link_libraries(mpr_match INTERFACE mpr_match_descriptors mpr_match_matcher mpr_match_eval
                                          mpr_match_build mpr_match_tune)
target_link_libraries(mpr_match INTERFACE mpr_match_cnn)
install(TARGETS mpr_match EXPORT mprTargets)
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
