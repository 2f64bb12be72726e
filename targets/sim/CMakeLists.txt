# targets/sim: the simulated robot (MuJoCo 2.2.2, headless rendering through OSMesa).
# Debian's mujoco CMake package names an include path of a package it does not depend on,
# so the library is found directly.
find_library(MUJOCO_LIBRARY mujoco REQUIRED)
find_path(MUJOCO_INCLUDE_DIR mujoco/mujoco.h REQUIRED)
find_library(OSMESA_LIBRARY OSMesa REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)
file(GLOB SMODP_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
list(FILTER SMODP_SIM_SOURCES EXCLUDE REGEX "/dds_[^/]*\\.cc$")  # smodp_sim_dds below
add_library(smodp_sim STATIC ${SMODP_SIM_SOURCES})
target_include_directories(smodp_sim PUBLIC include PRIVATE src ${HDF5_INCLUDE_DIRS} ${MUJOCO_INCLUDE_DIR})
target_link_libraries(smodp_sim PUBLIC ${MUJOCO_LIBRARY} ${OSMESA_LIBRARY} ${HDF5_C_LIBRARIES}
                                       nlohmann_json::nlohmann_json smodp_models_io smodp_sdk Threads::Threads smodp::opencv)

# The simulated robot over DDS (src/dds_*.cc): `smodp sim serve`, `smodp eval --via-dds`.
if(TARGET smodp_dds)
  file(GLOB SMODP_SIM_DDS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/dds_*.cc)
  add_library(smodp_sim_dds STATIC ${SMODP_SIM_DDS_SOURCES})
  target_include_directories(smodp_sim_dds PRIVATE src)
  target_link_libraries(smodp_sim_dds PUBLIC smodp_sim smodp_dds)
endif()
