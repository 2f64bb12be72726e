# `smodp profile`'s report: the profiled session, profile.json, the Chrome trace and the PNGs.
# Demonstrations (--data) need the trainer's HDF5 reader, closed-loop episodes (--sim) the
# simulator; each is compiled in when its library is part of the build.
find_package(nlohmann_json REQUIRED)
add_library(smodp_profile STATIC session.cc report.cc trace.cc pictures.cc sources.cc)
target_include_directories(smodp_profile PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(smodp_profile PUBLIC smodp_runtime nlohmann_json::nlohmann_json
                                    PRIVATE smodp::opencv)
if(TARGET smodp_trainer)
  target_link_libraries(smodp_profile PRIVATE smodp_trainer)
  target_compile_definitions(smodp_profile PRIVATE SMODP_PROFILE_HAVE_DATA=1)
endif()
if(SMODP_BUILD_SIM)  # defined later (targets/), linked by name
  target_link_libraries(smodp_profile PRIVATE smodp_sim)
  target_compile_definitions(smodp_profile PRIVATE SMODP_PROFILE_HAVE_SIM=1)
endif()
