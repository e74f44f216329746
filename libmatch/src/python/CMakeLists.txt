# The `mpr` Python module (pybind11, for the system Python 3). Built into <build>/python/ so
# that PYTHONPATH=<build>/python finds it; installed into MPR_PYTHON_INSTALL_DIR.
# Links the on-device matcher (map view + matcher) and the map reader, nothing heavier.
pybind11_add_module(mpr_python MODULE mpr_module.cc)
set_target_properties(mpr_python PROPERTIES
  OUTPUT_NAME mpr
  LIBRARY_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}/python")
target_link_libraries(mpr_python PRIVATE mpr_match_matcher mpr_match_descriptors mpr_map_reader mpr_map_sign)
mpr_set_warnings(mpr_python)
install(TARGETS mpr_python LIBRARY DESTINATION "${MPR_PYTHON_INSTALL_DIR}")
