# OpenCV as the interface target smodp::opencv (core, imgproc, imgcodecs). Debian's
# libopencv-*-dev packages ship no OpenCVConfig.cmake without the whole libopencv-dev, so the
# headers and libraries are found directly.
find_path(SMODP_OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
add_library(smodp_opencv INTERFACE)
target_include_directories(smodp_opencv SYSTEM INTERFACE ${SMODP_OPENCV_INCLUDE_DIR})
foreach(m core imgproc imgcodecs)
  find_library(SMODP_OPENCV_LIB_${m} opencv_${m} REQUIRED)
  target_link_libraries(smodp_opencv INTERFACE ${SMODP_OPENCV_LIB_${m}})
endforeach()
add_library(smodp::opencv ALIAS smodp_opencv)
