# What `cmake --install` puts in a prefix, and the Debian packages CPack makes of it
# (docs/deploy.md). Components:
#   runtime  libsmodp.so.MAJOR (the C API), what a robot needs to run a linked controller;
#   dev      headers, the C++ static libraries, smodpConfig.cmake, smodp.pc;
#   tools    the `smodp` tool, the node's config, its systemd unit, the documentation.
# Nothing installed names the source or build tree.
include(CMakePackageConfigHelpers)
set(SMODP_CMAKE_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/smodp)

# Namespaced names: smodp::runtime, smodp::sdk, smodp::c, smodp::dds, ...
set(SMODP_EXPORTED smodp_models_core:models_core smodp_kernels:kernels smodp_runtime:runtime
                   smodp_exec:exec smodp_sdk:sdk smodp_c:c smodp_preprocess:preprocess smodp_dds:dds)
set(SMODP_EXPORTED_TARGETS "")
foreach(pair ${SMODP_EXPORTED})
  string(REPLACE ":" ";" pair ${pair})
  list(GET pair 0 target)
  list(GET pair 1 name)
  if(TARGET ${target})
    set_target_properties(${target} PROPERTIES EXPORT_NAME ${name})
    if(NOT TARGET smodp::${name})
      add_library(smodp::${name} ALIAS ${target})
    endif()
    list(APPEND SMODP_EXPORTED_TARGETS ${target})
  endif()
endforeach()
list(REMOVE_ITEM SMODP_EXPORTED_TARGETS smodp_c)

install(TARGETS smodp_c EXPORT smodpTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT runtime NAMELINK_SKIP)
install(TARGETS smodp_c EXPORT smodpTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev NAMELINK_ONLY)
install(TARGETS ${SMODP_EXPORTED_TARGETS} EXPORT smodpTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev)

# Headers: the C API, the SDK, the runtime and the model contract's core (what the runtime's
# headers include). The trainer's and converter's headers are not part of the SDK.
install(FILES sdk/include/smodp/smodp.h ${SMODP_GENERATED_INCLUDE_DIR}/smodp/version.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/smodp COMPONENT dev)
install(FILES sdk/include/smodp/sdk/policy_runner.h sdk/include/smodp/sdk/action_scheduler.h
              sdk/include/smodp/sdk/action_limits.h sdk/include/smodp/sdk/trajectory.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/smodp/sdk COMPONENT dev)
if(TARGET smodp_preprocess)
  install(FILES sdk/include/smodp/sdk/preprocess.h
          DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/smodp/sdk COMPONENT dev)
endif()
install(DIRECTORY runtime/include/smodp/runtime DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/smodp
        COMPONENT dev)
foreach(h config.h crc32c.h diffusion.h int4_layout.h int8_layout.h normalize.h tensors.h
          text_encoder.h)
  install(FILES models/include/smodp/models/${h}
          DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/smodp/models COMPONENT dev)
endforeach()
if(TARGET smodp_dds)
  install(DIRECTORY sdk/src/dds/include/smodp/dds DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/smodp
          COMPONENT dev)
  get_target_property(SMODP_DDS_MSG_DIR smodp_dds_types INTERFACE_INCLUDE_DIRECTORIES)
  # idlc writes the paths it was run with into each header's comment; they are cut on install.
  foreach(m builtin_interfaces std_msgs sensor_msgs trajectory_msgs diagnostic_msgs smodp_msgs)
    install(CODE "
      file(READ \"${SMODP_DDS_MSG_DIR}/${m}.h\" text)
      string(REGEX REPLACE \"(File name|Source): [^\\n]*/\" \"\\\\1: \" text \"\${text}\")
      file(WRITE \"${CMAKE_BINARY_DIR}/package/msgs/${m}.h\" \"\${text}\")
      file(INSTALL \"${CMAKE_BINARY_DIR}/package/msgs/${m}.h\"
           DESTINATION \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_INCLUDEDIR}/smodp/dds/msgs\")"
      COMPONENT dev)
  endforeach()
endif()

# CMake package: find_package(smodp [version]) accepts the same major version.
if(TARGET smodp_dds)
  set(SMODP_CONFIG_HAS_DDS ON)
else()
  set(SMODP_CONFIG_HAS_DDS OFF)
endif()
install(EXPORT smodpTargets NAMESPACE smodp:: DESTINATION ${SMODP_CMAKE_INSTALL_DIR}
        COMPONENT dev)
configure_package_config_file(cmake/package/smodpConfig.cmake.in
                              ${CMAKE_BINARY_DIR}/package/smodpConfig.cmake
                              INSTALL_DESTINATION ${SMODP_CMAKE_INSTALL_DIR})
write_basic_package_version_file(${CMAKE_BINARY_DIR}/package/smodpConfigVersion.cmake
                                 VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_BINARY_DIR}/package/smodpConfig.cmake
              ${CMAKE_BINARY_DIR}/package/smodpConfigVersion.cmake
        DESTINATION ${SMODP_CMAKE_INSTALL_DIR} COMPONENT dev)
# pkg-config for the C API: `cc app.c $(pkg-config --cflags --libs smodp)`. The prefix is
# found from the .pc file's own place, so the file is right wherever the tree is installed.
string(REGEX MATCHALL "[^/]+" SMODP_LIBDIR_PARTS "${CMAKE_INSTALL_LIBDIR}/pkgconfig")
set(SMODP_PC_PREFIX "\${pcfiledir}")
foreach(part ${SMODP_LIBDIR_PARTS})
  string(APPEND SMODP_PC_PREFIX "/..")
endforeach()
configure_file(cmake/package/smodp.pc.in ${CMAKE_BINARY_DIR}/package/smodp.pc @ONLY)
install(FILES ${CMAKE_BINARY_DIR}/package/smodp.pc
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT dev)

# The tool, the node's default config and service, the documentation.
if(TARGET smodp)
  set_target_properties(smodp PROPERTIES INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
  install(TARGETS smodp RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT tools)
  install(FILES sdk/config/node.json sdk/config/node_bimanual.json sdk/config/cyclonedds.xml
          DESTINATION ${CMAKE_INSTALL_DATADIR}/smodp/config COMPONENT tools)
  install(FILES sdk/config/systemd/smodp-node.service
          DESTINATION lib/systemd/system COMPONENT tools)
  install(FILES sdk/config/systemd/smodp-node.default
          DESTINATION ${CMAKE_INSTALL_DATADIR}/smodp/config COMPONENT tools)
  # The shipped policies, so that `smodp demo` and the node's quick start work from a package.
  install(DIRECTORY targets/sim/policies/ DESTINATION ${CMAKE_INSTALL_DATADIR}/smodp/policies
          COMPONENT tools FILES_MATCHING PATTERN "*.smodp" PATTERN "README.md")
  install(DIRECTORY docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT tools)
  install(FILES README.md BENCHMARKS.md DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT tools)
endif()

include(cmake/cpack.cmake)
