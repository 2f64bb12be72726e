# Debian packages (cpack -G DEB in the build tree), one per install component:
#   libsmodp0      runtime: libsmodp.so.0, the C API
#   libsmodp-dev   dev: headers, static C++ libraries, CMake and pkg-config files
#   smodp-tools    tools: the smodp tool (train, convert, eval, node, ...), node service, docs
# For arm64 (targets/aarch64/toolchain.cmake) the cross build has no trainer, simulator or DDS,
# so it makes libsmodp0 and libsmodp-dev only. Package for the architecture's baseline:
# configure with -DSMODP_TRAINER_NATIVE=OFF (the runtime picks its SIMD path at run time).
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME smodp)
set(CPACK_PACKAGE_VENDOR "SMoDP Edge SDK")
set(CPACK_PACKAGE_CONTACT "SMoDP Edge SDK maintainers <smodp@localhost>")
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "Mixture-of-experts diffusion policies on a robot's onboard CPU")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_STRIP_FILES ON)  # a robot needs no symbols; debug builds are for development trees
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)

if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(aarch64|arm64)$")
  set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE arm64)
else()
  set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE amd64)
endif()

if(CMAKE_CROSSCOMPILING)
  # dpkg-shlibdeps needs the target's libraries installed as packages; the cross toolchain's
  # are not, so the dependencies of the cross-built library are stated.
  set(CPACK_DEBIAN_RUNTIME_PACKAGE_DEPENDS "libc6 (>= 2.34), libstdc++6 (>= 12), libgcc-s1")
else()
  set(CPACK_DEBIAN_RUNTIME_PACKAGE_SHLIBDEPS ON)
  set(CPACK_DEBIAN_TOOLS_PACKAGE_SHLIBDEPS ON)
endif()

set(CPACK_COMPONENTS_ALL runtime dev)
if(TARGET smodp)
  list(APPEND CPACK_COMPONENTS_ALL tools)
endif()

set(CPACK_DEBIAN_RUNTIME_PACKAGE_NAME libsmodp${PROJECT_VERSION_MAJOR})
set(CPACK_COMPONENT_RUNTIME_DESCRIPTION
    "SMoDP Edge SDK runtime\n libsmodp.so: load a .smodp policy and sample action chunks through the C API.")

set(CPACK_DEBIAN_DEV_PACKAGE_NAME libsmodp-dev)
set(CPACK_COMPONENT_DEV_DESCRIPTION
    "SMoDP Edge SDK development files\n Headers, the C++ runtime and SDK as static libraries, CMake package (find_package(smodp)) and pkg-config file.")
set(SMODP_DEV_DEPENDS "libsmodp${PROJECT_VERSION_MAJOR} (= ${PROJECT_VERSION})")
if(TARGET smodp_preprocess)
  string(APPEND SMODP_DEV_DEPENDS ", libopencv-imgproc-dev, libopencv-core-dev")
endif()
if(TARGET smodp_dds)
  string(APPEND SMODP_DEV_DEPENDS ", cyclonedds-dev")
endif()
set(CPACK_DEBIAN_DEV_PACKAGE_DEPENDS "${SMODP_DEV_DEPENDS}")
set(CPACK_DEBIAN_DEV_PACKAGE_SECTION libdevel)

set(CPACK_DEBIAN_TOOLS_PACKAGE_NAME smodp-tools)
set(CPACK_COMPONENT_TOOLS_DESCRIPTION
    "SMoDP Edge SDK tools\n The smodp command (train, convert, inspect, eval, bench, profile, node) and the policy node as a systemd service (smodp-node.service, /etc/smodp/node.json).")
set(CPACK_DEBIAN_TOOLS_PACKAGE_CONTROL_EXTRA ${CMAKE_SOURCE_DIR}/cmake/package/tools.postinst)

include(CPack)
