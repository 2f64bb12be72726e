# smodp_c: the C API (include/smodp/smodp.h) over PolicyRunner, as the shared library
# libsmodp.so. Only smodp_* symbols are exported (hidden visibility, and a version script for
# the static libraries linked in); the SONAME carries the major version.
add_library(smodp_c SHARED capi.cc capi_exec.cc)
set_target_properties(smodp_c PROPERTIES
  OUTPUT_NAME smodp
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}
  C_VISIBILITY_PRESET hidden
  CXX_VISIBILITY_PRESET hidden
  VISIBILITY_INLINES_HIDDEN ON
  LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/smodp.map)
target_link_options(smodp_c PRIVATE
                    "LINKER:--version-script=${CMAKE_CURRENT_SOURCE_DIR}/smodp.map"
                    "LINKER:--exclude-libs,ALL")
# Every symbol resolved at link time, except in sanitizer builds: clang leaves the sanitizer
# runtime out of shared libraries, for the executable that loads them to provide.
if(SMODP_SANITIZE STREQUAL "")
  target_link_options(smodp_c PRIVATE "LINKER:--no-undefined")
endif()
target_include_directories(smodp_c PUBLIC
                           $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/../../include>
                           $<BUILD_INTERFACE:${SMODP_GENERATED_INCLUDE_DIR}>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(smodp_c PRIVATE smodp_sdk)
if(TARGET smodp_preprocess)
  target_link_libraries(smodp_c PRIVATE smodp_preprocess)
  target_compile_definitions(smodp_c PRIVATE SMODP_HAVE_PREPROCESS=1)
endif()
add_library(smodp::c ALIAS smodp_c)
