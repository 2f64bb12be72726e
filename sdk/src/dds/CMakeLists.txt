# smodp_dds: ROS 2-compatible message types (sdk/idl, compiled by idlc), a thin C++ layer over
# Cyclone DDS's C API, and the policy node behind `smodp node`.
find_package(CycloneDDS REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)

set(SMODP_IDL_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../../idl)
set(SMODP_IDL_FILES
    ${SMODP_IDL_DIR}/builtin_interfaces.idl ${SMODP_IDL_DIR}/std_msgs.idl
    ${SMODP_IDL_DIR}/sensor_msgs.idl ${SMODP_IDL_DIR}/trajectory_msgs.idl
    ${SMODP_IDL_DIR}/diagnostic_msgs.idl ${SMODP_IDL_DIR}/smodp_msgs.idl)
idlc_generate(TARGET smodp_dds_types FILES ${SMODP_IDL_FILES} INCLUDES ${SMODP_IDL_DIR}
              DEFAULT_EXTENSIBILITY final)

add_library(smodp_dds STATIC participant.cc node_config.cc node_checks.cc node.cc node_publish.cc
                             node_limits.cc node_trajectory.cc)
# Installed, the generated message headers live in include/smodp/dds/msgs and their code is
# inside libsmodp_dds.a.
target_include_directories(smodp_dds PUBLIC
                           $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/smodp/dds/msgs>)
target_link_libraries(smodp_dds PUBLIC $<BUILD_INTERFACE:smodp_dds_types> CycloneDDS::ddsc smodp_sdk
                      PRIVATE smodp_preprocess $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>
                              Threads::Threads)
