# apps/smodp: the `smodp` command-line tool. It may use every part of the tree (trainer,
# simulator, converter, SDK); see docs/architecture.md.
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)

# `smodp profile`'s report: the profiled session, profile.json, the Chrome trace and the PNGs.
# Demonstrations (--data) need the trainer's HDF5 reader, closed-loop episodes (--sim) the
# simulator; each is compiled in when its library is part of the build.
if(SMODP_WITH_OPENCV)
  add_library(smodp_profile STATIC profile/session.cc profile/report.cc profile/trace.cc
                                   profile/pictures.cc profile/sources.cc profile/output.cc
                                   profile/specialisation.cc)
  target_include_directories(smodp_profile PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/profile)
  target_link_libraries(smodp_profile PUBLIC smodp_runtime nlohmann_json::nlohmann_json
                                      PRIVATE smodp::opencv)
  if(TARGET smodp_trainer)
    target_link_libraries(smodp_profile PRIVATE smodp_trainer)
    target_compile_definitions(smodp_profile PRIVATE SMODP_PROFILE_HAVE_DATA=1)
  endif()
  if(TARGET smodp_sim)
    target_link_libraries(smodp_profile PRIVATE smodp_sim)
    target_compile_definitions(smodp_profile PRIVATE SMODP_PROFILE_HAVE_SIM=1)
  endif()
endif()

# Commands are one file each (src/cmd_*.cc); commands.cc lists them.
file(GLOB SMODP_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_executable(smodp ${SMODP_CLI_SOURCES})
target_compile_definitions(smodp PRIVATE SMODP_TOOL_VERSION="${SMODP_TOOL_VERSION}")
target_link_libraries(smodp PRIVATE smodp_models_io smodp_sdk smodp_runtime CLI11::CLI11)
if(TARGET smodp_sim)
  target_link_libraries(smodp PRIVATE smodp_sim)
  target_compile_definitions(smodp PRIVATE SMODP_HAVE_SIM=1)
endif()
if(TARGET smodp_dds)
  target_link_libraries(smodp PRIVATE smodp_dds)
  target_compile_definitions(smodp PRIVATE SMODP_HAVE_DDS=1)
  if(TARGET smodp_sim_dds)
    target_link_libraries(smodp PRIVATE smodp_sim_dds)
  endif()
endif()
if(TARGET smodp_profile)
  target_link_libraries(smodp PRIVATE smodp_profile)
  target_compile_definitions(smodp PRIVATE SMODP_HAVE_PROFILE=1)
endif()
foreach(lib smodp_converter smodp_trainer smodp_annotate)
  if(TARGET ${lib})
    target_link_libraries(smodp PRIVATE ${lib})
  endif()
endforeach()
