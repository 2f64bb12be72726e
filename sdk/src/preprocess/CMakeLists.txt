# smodp_preprocess: OpenCV camera-frame preprocessing (include/smodp/sdk/preprocess.h).
add_library(smodp_preprocess STATIC preprocess.cc)
target_include_directories(smodp_preprocess PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/../../include)
target_link_libraries(smodp_preprocess PRIVATE smodp::opencv)
