# Command-line tools: each is one thin CLI11 source file over one library call.
# mpr_tool(<name> <deps...>) builds tools/<name>.cc into the executable <name>.
function(mpr_tool name)
  mpr_add_executable(NAME ${name} INSTALL SOURCES ${name}.cc ${CMAKE_CURRENT_SOURCE_DIR}/tool_common.cc
                     DEPS CLI11::CLI11 mpr_tool_common ${ARGN})
endfunction()

# Shared CLI helpers (exit codes, "error: ..." printing, progress reporting). Not installed.
add_library(mpr_tool_common INTERFACE)
target_include_directories(mpr_tool_common INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(mpr_tool_common INTERFACE mpr_map_core)

mpr_tool(mapimport mpr_map_import)
mpr_tool(mapinfo mpr_map_ops mpr_map_import)
mpr_tool(mapbuild mpr_match_build mpr_match_cnn)
mpr_tool(mapvocab mpr_match_build mpr_map_writer)
mpr_tool(mapeval mpr_match_eval)
# `mapeval matcher` (helper "mateval"): its own source; it passes the map builder to match_eval.
target_sources(mapeval PRIVATE mapeval_matcher.cc)
target_link_libraries(mapeval PRIVATE mpr_match_build)
mpr_tool(mapmerge mpr_map_ops)
mpr_tool(maptrim mpr_map_ops)
mpr_tool(maptune mpr_match_tune mpr_match_cnn)
mpr_tool(mapmatch mpr_match_eval mpr_map_import mpr_match_tune mpr_match_cnn)
