# The naive float reference of the whole forward and sampler (reads models::Checkpoint).
if(NOT SMODP_RUNTIME_ONLY)
  add_library(smodp_reference STATIC reference.cc)
  target_include_directories(smodp_reference PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(smodp_reference PUBLIC smodp_models_io)
endif()
