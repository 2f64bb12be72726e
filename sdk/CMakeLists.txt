# sdk/: the library a robot links: PolicyRunner (C++), the C API (libsmodp.so), camera-frame
# preprocessing (OpenCV) and the DDS policy node. It depends on the runtime's public API only;
# the `smodp` tool lives in apps/smodp.

# Executing chunks on a robot (include/smodp/sdk/action_scheduler.h, action_limits.h): the
# scheduler and the safety limits. The standard library only, so a controller can link it
# without the runtime, DDS or OpenCV.
add_library(smodp_exec STATIC src/exec/action_scheduler.cc src/exec/action_limits.cc
                       src/exec/trajectory.cc)
target_include_directories(smodp_exec PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                             $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(smodp_exec PUBLIC cxx_std_17)

# The public C++ API (include/smodp/sdk): model mapping, arena and policy in one object.
add_library(smodp_sdk STATIC src/api/policy_runner.cc)
target_include_directories(smodp_sdk PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                            $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(smodp_sdk PUBLIC smodp_runtime smodp_exec)
if(SMODP_WITH_OPENCV)
  add_subdirectory(src/preprocess)
endif()
if(SMODP_WITH_DDS AND SMODP_WITH_OPENCV)  # the node preprocesses camera frames with OpenCV
  add_subdirectory(src/dds)
endif()
add_subdirectory(src/capi)
