# mpr_add_library(NAME <target> ALIAS <alias> SOURCES ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
# One small library per concept. Public headers live in <lib>/include, private code in <lib>/src.
function(mpr_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wno-unused-parameter)
endfunction()

function(mpr_apply_sanitizers target)
  if(MPR_SANITIZE)
    string(REPLACE ";" "," _san "${MPR_SANITIZE}")
    # Debug information comes from the build type (.ci/sanitize.sh: -O1 -g1, line tables).
    target_compile_options(${target} PRIVATE -fsanitize=${_san} -fno-omit-frame-pointer)
    # PUBLIC: whoever links an instrumented static library (our tests, an installed consumer)
    # needs the sanitizer runtime too.
    target_link_options(${target} PUBLIC -fsanitize=${_san})
  endif()
endfunction()

function(mpr_add_library)
  cmake_parse_arguments(A "" "NAME;ALIAS;INCLUDE_ROOT" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${A_NAME} ${A_SOURCES})
  if(A_ALIAS)
    add_library(mpr::${A_ALIAS} ALIAS ${A_NAME})
    set_target_properties(${A_NAME} PROPERTIES EXPORT_NAME ${A_ALIAS})
  endif()
  target_compile_features(${A_NAME} PUBLIC cxx_std_17)
  set_target_properties(${A_NAME} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_include_directories(${A_NAME} PUBLIC
    $<BUILD_INTERFACE:${A_INCLUDE_ROOT}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
    PRIVATE ${A_INCLUDE_ROOT}/src)
  target_link_libraries(${A_NAME} PUBLIC ${A_PUBLIC_DEPS} PRIVATE ${A_PRIVATE_DEPS})
  mpr_set_warnings(${A_NAME})
  mpr_apply_sanitizers(${A_NAME})
  install(TARGETS ${A_NAME} EXPORT mprTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
          LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
endfunction()

# mpr_add_executable(NAME <target> SOURCES ... DEPS ...)
function(mpr_add_executable)
  cmake_parse_arguments(A "INSTALL" "NAME" "SOURCES;DEPS" ${ARGN})
  add_executable(${A_NAME} ${A_SOURCES})
  target_compile_features(${A_NAME} PRIVATE cxx_std_17)
  target_link_libraries(${A_NAME} PRIVATE ${A_DEPS})
  mpr_set_warnings(${A_NAME})
  mpr_apply_sanitizers(${A_NAME})
  if(A_INSTALL)
    install(TARGETS ${A_NAME} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endif()
endfunction()
