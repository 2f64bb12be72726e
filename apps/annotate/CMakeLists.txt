# smodp_annotate: offline skill annotation with a vision-language model behind an
# OpenAI-compatible HTTP endpoint (docs/annotation.md). Needs HDF5 (demonstrations), libcurl
# and OpenCV (frame encoding); skipped when one of them is not available.
find_package(HDF5 COMPONENTS C)
find_package(CURL)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)
# Debian's split OpenCV packages ship no CMake config, so the libraries are found directly.
if(SMODP_WITH_OPENCV)
  find_path(SMODP_OPENCV_INCLUDE opencv2/imgcodecs.hpp PATH_SUFFIXES opencv4)
  foreach(part core imgproc imgcodecs)
    find_library(SMODP_OPENCV_${part} opencv_${part})
    list(APPEND SMODP_OPENCV_LIBS ${SMODP_OPENCV_${part}})
  endforeach()
endif()
if(NOT HDF5_FOUND OR NOT CURL_FOUND OR NOT SMODP_WITH_OPENCV OR NOT SMODP_OPENCV_INCLUDE
   OR NOT SMODP_OPENCV_core OR NOT SMODP_OPENCV_imgproc OR NOT SMODP_OPENCV_imgcodecs)
  message(STATUS "smodp annotate: skipped (needs HDF5, libcurl and OpenCV)")
  return()
endif()

add_library(smodp_annotate STATIC src/answer.cc src/annotator.cc src/demos.cc src/http.cc src/image.cc
                                  src/tools.cc)
target_include_directories(smodp_annotate PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(smodp_annotate SYSTEM PRIVATE ${HDF5_INCLUDE_DIRS}
                                                         ${SMODP_OPENCV_INCLUDE})
target_link_libraries(smodp_annotate PRIVATE ${HDF5_C_LIBRARIES} CURL::libcurl smodp_models_io
                                             ${SMODP_OPENCV_LIBS}
                      PUBLIC nlohmann_json::nlohmann_json Threads::Threads)
# Lets the CLI compile `smodp annotate` only into builds that have it.
target_compile_definitions(smodp_annotate PUBLIC SMODP_HAVE_ANNOTATE=1)
