# sdk/: the library a robot links: PolicyRunner (C++), the C API (libsmodp.so), camera-frame
# preprocessing (OpenCV) and the DDS policy node. It depends on the runtime's public API only;
# the `smodp` tool lives in apps/smodp.

# The public C++ API (include/smodp/sdk): model mapping, arena and policy in one object.
add_library(smodp_sdk STATIC src/api/policy_runner.cc)
target_include_directories(smodp_sdk PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                            $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(smodp_sdk PUBLIC smodp_runtime)
if(SMODP_WITH_OPENCV)
  add_subdirectory(src/preprocess)
endif()
if(SMODP_WITH_DDS AND SMODP_WITH_OPENCV)  # the node preprocesses camera frames with OpenCV
  add_subdirectory(src/dds)
endif()
add_subdirectory(src/capi)
