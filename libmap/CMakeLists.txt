# libmap: the route-map format, geodesy, grid index, traversal import and map operations.
# Layering (each line depends only on those above it):
#   map_core    status, file utilities, route-map model, geodesy, grid index
#   map_import  traversal manifests, OpenMPR / image-list importers, ground truth   (core)
#   map_h5      private RAII layer over HDF5 (no hid_t escapes it)                  (core)
#   map_reader  read + validate + upgrade map files                                 (core, h5)
#   map_writer  write map files atomically (validates through map_reader)           (core, h5, reader)
#   map_ops     info / GeoJSON, merge, trim                                         (reader, writer)
set(MAP_ROOT ${CMAKE_CURRENT_SOURCE_DIR})

mpr_add_library(NAME mpr_map_core ALIAS map_core INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/status.cc src/file_util.cc src/route_map.cc src/traversal.cc src/geodesy.cc
          src/grid_index.cc
  PUBLIC_DEPS nlohmann_json::nlohmann_json
  PRIVATE_DEPS mpr_GeographicLib OpenSSL::Crypto)

mpr_add_library(NAME mpr_map_import ALIAS map_import INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/manifest.cc src/import_openmpr.cc src/import_images.cc src/ground_truth.cc
          src/traversal_loader.cc src/csv.cc src/import_common.cc src/derived_gnss.cc
          src/import_job.cc
  PUBLIC_DEPS mpr_map_core
  PRIVATE_DEPS opencv_core opencv_imgcodecs)

mpr_add_library(NAME mpr_map_h5 ALIAS map_h5 INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/h5/h5.cc
  PUBLIC_DEPS mpr_map_core
  PRIVATE_DEPS mpr_hdf5)
target_link_libraries(mpr_map_h5 INTERFACE $<BUILD_INTERFACE:mpr_hdf5>)

mpr_add_library(NAME mpr_map_reader ALIAS map_reader INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/map_reader.cc src/map_validate.cc src/map_upgrade.cc
  PUBLIC_DEPS mpr_map_core
  PRIVATE_DEPS mpr_map_h5 mpr_hdf5)

mpr_add_library(NAME mpr_map_writer ALIAS map_writer INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/map_writer.cc
  PUBLIC_DEPS mpr_map_core mpr_map_reader
  PRIVATE_DEPS mpr_map_h5 mpr_hdf5)

mpr_add_library(NAME mpr_map_ops ALIAS map_ops INCLUDE_ROOT ${MAP_ROOT}
  SOURCES src/map_info.cc src/map_merge.cc src/map_trim.cc src/map_ops_common.cc src/geofence.cc
  PUBLIC_DEPS mpr_map_reader mpr_map_writer
  PRIVATE_DEPS mpr_GeographicLib)
target_compile_definitions(mpr_map_ops PRIVATE MPR_VERSION="${PROJECT_VERSION}")

add_library(mpr_map INTERFACE)
add_library(mpr::map ALIAS mpr_map)
set_target_properties(mpr_map PROPERTIES EXPORT_NAME map)
target_link_libraries(mpr_map INTERFACE mpr_map_core mpr_map_import mpr_map_reader mpr_map_writer
                                        mpr_map_ops)
install(TARGETS mpr_map EXPORT mprTargets)
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
