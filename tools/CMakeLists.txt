# Command-line tools: each is one thin CLI11 source file over one library call.
# mpr_tool(<name> <deps...>) builds tools/<name>.cc into the executable <name>.
function(mpr_tool name)
  mpr_add_executable(NAME ${name} INSTALL SOURCES ${name}.cc
                     DEPS CLI11::CLI11 mpr_tool_common ${ARGN})
endfunction()

# Shared CLI helpers (exit codes, "error: ..." printing, progress reporting). Not installed;
# compiled once for every tool (CLI11's header makes it one of the slower sources).
add_library(mpr_tool_common STATIC tool_common.cc)
target_include_directories(mpr_tool_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(mpr_tool_common PUBLIC CLI11::CLI11 mpr_map_core mpr_map_reader)
target_compile_features(mpr_tool_common PUBLIC cxx_std_17)
mpr_set_warnings(mpr_tool_common)
mpr_apply_sanitizers(mpr_tool_common)

mpr_tool(mapimport mpr_map_import)
mpr_tool(mapinfo mpr_map_ops mpr_map_import)
mpr_tool(mapbuild mpr_match_build mpr_match_cnn mpr_map_sign)
mpr_tool(mapvocab mpr_match_build mpr_map_writer)
mpr_tool(mapeval mpr_match_eval)
# `mapeval matcher`: its own source; it passes the map builder to match_eval. Its dataset
# descriptions (eval_datasets.json) are built into the tool, so that an installed mapeval runs
# without the source tree, and installed as share/mpr/eval_datasets.json to copy and edit.
target_sources(mapeval PRIVATE mapeval_matcher.cc)
target_link_libraries(mapeval PRIVATE mpr_match_build)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS eval_datasets.json)
file(READ eval_datasets.json MPR_EVAL_DATASETS_JSON)
configure_file(eval_datasets_builtin.h.in ${CMAKE_CURRENT_BINARY_DIR}/eval_datasets_builtin.h
               @ONLY)
target_include_directories(mapeval PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
install(FILES eval_datasets.json DESTINATION ${CMAKE_INSTALL_DATADIR}/mpr)
mpr_tool(mapmerge mpr_map_ops)
mpr_tool(maptrim mpr_map_ops)
mpr_tool(mapcalibrate mpr_match_build mpr_map_sign)
mpr_tool(mapindex mpr_match_build mpr_map_sign)
mpr_tool(mapsign mpr_map_sign mpr_map_reader)
mpr_tool(maptune mpr_match_tune mpr_match_cnn mpr_map_sign)
mpr_tool(mapmatch mpr_match_eval mpr_map_import mpr_match_tune mpr_match_live mpr_match_cnn)
