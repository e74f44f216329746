# libmatch: descriptors, the online matcher, evaluation, map building and tuning.
# One CMake target per folder: sources in src/<module>/, public headers in
# include/mpr/match/<module>/. Layering (each line depends only on those above it, and on
# libmap):
#   descriptors  match_descriptors  descriptor interface, GIST, LDB, ORB BoW  (map_core)
#   cnn          match_cnn          CNN activations through OpenCV DNN        (descriptors)
#   ann          match_ann          HNSW graphs over dense channels (FAISS)   (descriptors, map_reader)
#   matcher      match_matcher      read-only map view + online matcher       (ann, descriptors, map_reader)
#   live         match_live         video/camera frames, NMEA/gpsd fixes      (matcher, map_import)
#   eval         match_eval         metrics, PR curves, pictures, harnesses   (matcher, map_import;
#                                   the option structs of build/ and cnn/ by header only: the
#                                   map builder is passed in as a function, never linked)
#   tune         match_tune         GA weight search, sweeps, params files    (eval, map_writer)
#   build        match_build        mapbuild / mapvocab pipelines             (descriptors, matcher, map_import, map_writer)
# The on-device matcher (src/matcher/) includes only mpr/match/{descriptors,ann,matcher}/ and
# mpr/map/{core,reader,sign}/ headers.
# The on-device matcher links neither the map writer nor the DNN module.
set(MATCH_ROOT ${CMAKE_CURRENT_SOURCE_DIR})

mpr_add_library(NAME mpr_match_descriptors ALIAS match_descriptors INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/descriptors/descriptor.cc src/descriptors/preprocess.cc src/descriptors/gist.cc src/descriptors/ldb.cc src/descriptors/distance.cc
          src/descriptors/orb_bow.cc src/descriptors/vocabulary.cc src/descriptors/bow_index.cc src/descriptors/parallel.cc src/descriptors/json_params.cc
  PUBLIC_DEPS mpr_map_core opencv_core opencv_imgproc
  PRIVATE_DEPS opencv_features2d opencv_imgcodecs Threads::Threads OpenSSL::Crypto fftw3f)

# Only the map builder and tools that ask for it link the DNN module; the matcher does not.
# The shipped network is committed converted (src/cnn/networks/README.md says why) and compiled
# into the library with .incbin; its hash, taken here, is part of the compile command so that a
# changed file rebuilds the object (also through ccache) and is checked against the linked bytes.
set(MPR_SHIPPED_MOBILENET ${MATCH_ROOT}/src/cnn/networks/mobilenet_v1_0.5_trunk.onnx)
file(SHA256 ${MPR_SHIPPED_MOBILENET} MPR_SHIPPED_MOBILENET_SHA256)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${MPR_SHIPPED_MOBILENET})
mpr_add_library(NAME mpr_match_cnn ALIAS match_cnn INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/cnn/cnn.cc src/cnn/shipped_networks.cc
  PUBLIC_DEPS mpr_match_descriptors
  PRIVATE_DEPS opencv_dnn opencv_imgproc)
set_source_files_properties(src/cnn/shipped_networks.cc PROPERTIES
  OBJECT_DEPENDS ${MPR_SHIPPED_MOBILENET}
  COMPILE_DEFINITIONS "MPR_SHIPPED_MOBILENET_FILE=\"${MPR_SHIPPED_MOBILENET}\";MPR_SHIPPED_MOBILENET_SHA256=\"${MPR_SHIPPED_MOBILENET_SHA256}\"")

# Ungated search: FAISS's HNSW graph over the channels' own rows (Debian libfaiss-dev; its
# headers stay private, only hnsw_index.h is public).
mpr_add_library(NAME mpr_match_ann ALIAS match_ann INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/ann/hnsw_index.cc
  PUBLIC_DEPS mpr_match_descriptors mpr_map_reader
  PRIVATE_DEPS faiss OpenMP::OpenMP_CXX)

mpr_add_library(NAME mpr_match_matcher ALIAS match_matcher INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/matcher/map_view.cc src/matcher/matcher.cc src/matcher/cone.cc
          src/matcher/calibration.cc
  PUBLIC_DEPS mpr_match_descriptors mpr_match_ann mpr_map_reader)

# Live input (video files, cameras, NMEA streams, gpsd) for mapmatch and device apps.
mpr_add_library(NAME mpr_match_live ALIAS match_live INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/live/frame_source.cc src/live/fix_source.cc src/live/live_matching.cc
  PUBLIC_DEPS mpr_match_matcher
  PRIVATE_DEPS mpr_map_import opencv_videoio Threads::Threads ${MPR_LIBGPS})
target_include_directories(mpr_match_live PRIVATE ${MPR_LIBGPS_INCLUDE_DIR})

mpr_add_library(NAME mpr_match_eval ALIAS match_eval INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/eval/metrics.cc src/eval/evaluation.cc src/eval/plots.cc src/eval/query_stream.cc src/eval/descriptor_eval.cc
          src/eval/matcher_eval.cc src/eval/eval_datasets.cc
  PUBLIC_DEPS mpr_match_matcher mpr_map_import
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs)

# Tuning (genetic weight search, sweeps, threshold) and parameter files.
mpr_add_library(NAME mpr_match_tune ALIAS match_tune INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/tune/genetic.cc src/tune/tuning.cc src/tune/params_file.cc src/tune/tune_plots.cc src/tune/tune_job.cc
  PUBLIC_DEPS mpr_match_eval
  PRIVATE_DEPS mpr_map_writer opencv_imgproc opencv_imgcodecs Threads::Threads)

mpr_add_library(NAME mpr_match_build ALIAS match_build INCLUDE_ROOT ${MATCH_ROOT}
  SOURCES src/build/map_builder.cc
  PUBLIC_DEPS mpr_match_descriptors mpr_match_cnn mpr_match_matcher mpr_map_import mpr_map_writer
              mpr_map_reader
  PRIVATE_DEPS opencv_imgcodecs Threads::Threads)
target_compile_definitions(mpr_match_build PRIVATE MPR_VERSION="${PROJECT_VERSION}")

add_library(mpr_match INTERFACE)
add_library(mpr::match ALIAS mpr_match)
set_target_properties(mpr_match PROPERTIES EXPORT_NAME match)
target_link_libraries(mpr_match INTERFACE mpr_match_descriptors mpr_match_ann mpr_match_matcher mpr_match_live mpr_match_eval
                                          mpr_match_build mpr_match_tune)
target_link_libraries(mpr_match INTERFACE mpr_match_cnn)
install(TARGETS mpr_match EXPORT mprTargets)
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

# The Python module (src/python/): over match_matcher and map_reader only.
if(MPR_PYTHON_FOUND)
  add_subdirectory(src/python)
endif()
