# libmap: the route-map format, geodesy, grid index, traversal import and map operations.
# One CMake target per folder: sources in src/<module>/, public headers in
# include/mpr/map/<module>/ (the GeographicLib arrangement: public headers apart, grouped like
# the sources). Layering (each line depends only on those above it):
#   core    map_core    status, text formatting, atomic files, route-map model, geodesy, grid
#                       (and the compact storage of float channels)
#   import  map_import  manifests, OpenMPR / image-list importers, ground truth, GNSS logs,
#                       video  (core)
#   h5      map_h5      private RAII layer over HDF5 and the file's object names (core)
#   sign    map_sign    Ed25519 map signatures, trusted key sets (OpenSSL)       (core)
#   reader  map_reader  read + validate + upgrade map files                      (core, h5, sign)
#   writer  map_writer  write map files atomically (validates through reader)    (core, h5, reader)
#   ops     map_ops     info / GeoJSON, merge, trim                              (reader, writer)
set(MAP_ROOT ${CMAKE_CURRENT_SOURCE_DIR})

mpr_add_library(NAME mpr_map_core ALIAS map_core INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/core/status.cc src/core/text_format.cc src/core/file_util.cc src/core/route_map.cc src/core/channel_storage.cc src/core/rows_digest.cc src/core/traversal.cc src/core/geodesy.cc
          src/core/grid_index.cc src/core/revisits.cc
  PUBLIC_DEPS nlohmann_json::nlohmann_json
  PRIVATE_DEPS mpr_GeographicLib OpenSSL::Crypto)

mpr_add_library(NAME mpr_map_import ALIAS map_import INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/import/manifest.cc src/import/import_openmpr.cc src/import/import_images.cc src/import/ground_truth.cc
          src/import/traversal_loader.cc src/import/csv.cc src/import/import_common.cc src/import/derived_gnss.cc
          src/import/import_job.cc src/import/gnss_log.cc src/import/gpx_log.cc
          src/import/video_import.cc src/import/exif.cc src/import/derived_appearance.cc
  PUBLIC_DEPS mpr_map_core opencv_core
  PRIVATE_DEPS opencv_imgcodecs opencv_videoio pugixml::pugixml exiv2lib)

mpr_add_library(NAME mpr_map_h5 ALIAS map_h5 INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/h5/h5.cc
  PUBLIC_DEPS mpr_map_core
  PRIVATE_DEPS mpr_hdf5)
target_link_libraries(mpr_map_h5 INTERFACE $<BUILD_INTERFACE:mpr_hdf5>)

# Signatures are checked on plain bytes, before HDF5 sees the file: no HDF5 here.
mpr_add_library(NAME mpr_map_sign ALIAS map_sign INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/sign/map_signature.cc
  PUBLIC_DEPS mpr_map_core
  PRIVATE_DEPS OpenSSL::Crypto)

mpr_add_library(NAME mpr_map_reader ALIAS map_reader INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/reader/map_reader.cc src/reader/map_validate.cc src/reader/map_upgrade.cc
  PUBLIC_DEPS mpr_map_core mpr_map_sign
  PRIVATE_DEPS mpr_map_h5 mpr_hdf5)

mpr_add_library(NAME mpr_map_writer ALIAS map_writer INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/writer/map_writer.cc
  PUBLIC_DEPS mpr_map_core mpr_map_reader
  PRIVATE_DEPS mpr_map_h5 mpr_hdf5)

mpr_add_library(NAME mpr_map_ops ALIAS map_ops INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/ops/map_info.cc src/ops/map_merge.cc src/ops/map_trim.cc src/ops/map_ops_common.cc src/ops/geofence.cc
          src/ops/strip_sources.cc
  PUBLIC_DEPS mpr_map_reader mpr_map_writer
  PRIVATE_DEPS mpr_GeographicLib)
target_compile_definitions(mpr_map_ops PRIVATE MPR_VERSION="${PROJECT_VERSION}")

add_library(mpr_map INTERFACE)
add_library(mpr::map ALIAS mpr_map)
set_target_properties(mpr_map PROPERTIES EXPORT_NAME map)
target_link_libraries(mpr_map INTERFACE mpr_map_core mpr_map_import mpr_map_sign mpr_map_reader mpr_map_writer
                                        mpr_map_ops)
install(TARGETS mpr_map EXPORT mprTargets)
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
