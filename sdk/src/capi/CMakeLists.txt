# smodp_c: the C API (include/smodp/smodp.h) over PolicyRunner.
add_library(smodp_c STATIC capi.cc)
target_include_directories(smodp_c PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/../../include)
target_link_libraries(smodp_c PRIVATE smodp_sdk)
if(TARGET smodp_preprocess)
  target_link_libraries(smodp_c PRIVATE smodp_preprocess)
  target_compile_definitions(smodp_c PRIVATE SMODP_HAVE_PREPROCESS=1)
endif()
