# Every dependency comes from a Debian 12 package (see .ci/install-deps.sh).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio features2d dnn)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(HDF5 1.10 REQUIRED COMPONENTS C)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(pugixml REQUIRED)  # GPX logs (libmap import)
find_package(exiv2 REQUIRED)    # EXIF geotags of photos (libmap import)
find_package(Threads REQUIRED)
include(MprGeographicLib)
# CLI11: the tools, and the config-file fuzz target (tests/fuzz, built with the tests).
if(MPR_BUILD_TOOLS OR MPR_BUILD_TESTS OR MPR_BUILD_FUZZERS)
  find_package(CLI11 2 REQUIRED)
endif()
if(MPR_BUILD_TESTS)
  find_package(Catch2 2 REQUIRED)
endif()

# HDF5 as an imported target (kept PRIVATE to the map I/O libraries).
if(NOT TARGET mpr_hdf5)
  add_library(mpr_hdf5 INTERFACE IMPORTED)
  set_target_properties(mpr_hdf5 PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${HDF5_C_INCLUDE_DIRS}"
    INTERFACE_LINK_LIBRARIES "${HDF5_C_LIBRARIES}"
    INTERFACE_COMPILE_DEFINITIONS "${HDF5_C_DEFINITIONS}")
endif()
