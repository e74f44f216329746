# Every dependency comes from a Debian 12 package (see .ci/install-deps.sh).
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d dnn videoio)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(HDF5 1.10 REQUIRED COMPONENTS C)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(pugixml REQUIRED)  # GPX logs (libmap import)
find_package(exiv2 REQUIRED)    # EXIF geotags of photos (libmap import)
find_package(Threads REQUIRED)
# FAISS (Debian libfaiss-dev) for the ungated-search graphs (libmatch ann). Its exported target
# links OpenMP::OpenMP_CXX without finding OpenMP itself, so OpenMP comes first.
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(faiss REQUIRED)
include(MprGeographicLib)
# CLI11: the tools, and the config-file fuzz target (tests/fuzz, built with the tests).
if(MPR_BUILD_TOOLS OR MPR_BUILD_TESTS OR MPR_BUILD_FUZZERS)
  find_package(CLI11 2 REQUIRED)
endif()
if(MPR_BUILD_TESTS)
  find_package(Catch2 2 REQUIRED)
endif()

# gpsd's client library (Debian libgps-dev), for the live gpsd fix source (match_live). A plain
# library path, so the exported targets need no imported target for it.
find_library(MPR_LIBGPS NAMES gps REQUIRED)
find_path(MPR_LIBGPS_INCLUDE_DIR gps.h REQUIRED)

# HDF5 as an imported target (kept PRIVATE to the map I/O libraries).
if(NOT TARGET mpr_hdf5)
  add_library(mpr_hdf5 INTERFACE IMPORTED)
  set_target_properties(mpr_hdf5 PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${HDF5_C_INCLUDE_DIRS}"
    INTERFACE_LINK_LIBRARIES "${HDF5_C_LIBRARIES}"
    INTERFACE_COMPILE_DEFINITIONS "${HDF5_C_DEFINITIONS}")
endif()

# Python module: Debian's pybind11 for the system Python 3 (/usr/bin/python3). Not built under
# sanitizers: an instrumented extension cannot be loaded into the uninstrumented interpreter.
set(MPR_PYTHON_FOUND OFF)
if(MPR_BUILD_PYTHON AND NOT MPR_SANITIZE)
  set(PYBIND11_FINDPYTHON ON)
  if(NOT Python_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(pybind11 2.6 CONFIG QUIET)
  if(pybind11_FOUND)
    set(MPR_PYTHON_FOUND ON)
    set(MPR_PYTHON_INSTALL_DIR "${CMAKE_INSTALL_LIBDIR}/python3/dist-packages" CACHE PATH
        "Where the mpr Python module is installed (relative to the prefix)")
  else()
    message(STATUS "pybind11 not found: the mpr Python module is not built (apt-get install pybind11-dev)")
  endif()
elseif(MPR_BUILD_PYTHON)
  message(STATUS "MPR_SANITIZE is set: the mpr Python module is not built")
endif()
