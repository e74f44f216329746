# Debian's GeographicLib ships only a Find module; wrap its result in an imported target.
if(NOT TARGET mpr_GeographicLib)
  list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)
  find_package(GeographicLib 2 REQUIRED)
  add_library(mpr_GeographicLib INTERFACE IMPORTED)
  set_target_properties(mpr_GeographicLib PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${GeographicLib_INCLUDE_DIRS}"
    INTERFACE_LINK_LIBRARIES "${GeographicLib_LIBRARIES}")
endif()
