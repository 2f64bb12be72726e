# smodp_preprocess: OpenCV camera-frame preprocessing (include/smodp/sdk/preprocess.h).
add_library(smodp_preprocess STATIC preprocess.cc)
target_include_directories(smodp_preprocess PUBLIC
                           $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/../../include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# Installed, the static library names OpenCV's libraries for the linker (Debian's -dev
# packages have no CMake config for them).
target_link_libraries(smodp_preprocess PRIVATE $<BUILD_INTERFACE:smodp::opencv>
                                               $<INSTALL_INTERFACE:opencv_imgproc>
                                               $<INSTALL_INTERFACE:opencv_core>)
