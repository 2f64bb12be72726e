# trainer/: the C++ trainer.
#   smodp_trainer_core  the math: ops, the model's forward/backward, the losses (Eigen only);
#   smodp_trainer       everything under src/ (data, optimiser, training loop, ...), so a new
#                       part only needs a file.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
# Debian's libopencv-*-dev packages ship no OpenCVConfig.cmake without libopencv-dev.
find_path(SMODP_OPENCV_INCLUDE opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
foreach(m core imgproc imgcodecs)
  find_library(SMODP_OPENCV_${m} opencv_${m} REQUIRED)
  list(APPEND SMODP_OPENCV_LIBS ${SMODP_OPENCV_${m}})
endforeach()

file(GLOB SMODP_TRAINER_CORE_SOURCES CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/src/ops/*.cc ${CMAKE_CURRENT_SOURCE_DIR}/src/model*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/src/losses*.cc)
add_library(smodp_trainer_core STATIC ${SMODP_TRAINER_CORE_SOURCES})
target_include_directories(smodp_trainer_core PUBLIC include PRIVATE src)
target_link_libraries(smodp_trainer_core PUBLIC smodp_models_io Eigen3::Eigen Threads::Threads)
# Training runs on the machine that builds it, so the matrix products (src/ops/gemm.cc, where
# the trainer spends most of its time) may use every vector instruction that machine has:
# Eigen's generic build is SSE only, and edge trains about 1.9x faster with AVX-512. Only that
# file: the rest of the trainer's Eigen code stays on the baseline (see gemm.h for why), and the
# runtime never gets this flag (it picks its SIMD at run time).
if(SMODP_TRAINER_NATIVE AND NOT CMAKE_CROSSCOMPILING)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native SMODP_HAS_MARCH_NATIVE)
  if(SMODP_HAS_MARCH_NATIVE)
    # No implicit contraction into fused multiply-adds (Eigen's kernels use FMA explicitly);
    # GCC 12 flags the placeholder operands of its own AVX-512 intrinsics once Eigen's packet
    # code is inlined ("'__Y' may be used uninitialized"), a false alarm.
    set(SMODP_GEMM_FLAGS -march=native -ffp-contract=off)
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
      list(APPEND SMODP_GEMM_FLAGS -Wno-maybe-uninitialized -Wno-uninitialized)
    endif()
    set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/ops/gemm.cc
                                PROPERTIES COMPILE_OPTIONS "${SMODP_GEMM_FLAGS}")
  endif()
endif()

file(GLOB_RECURSE SMODP_TRAINER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
list(REMOVE_ITEM SMODP_TRAINER_SOURCES ${SMODP_TRAINER_CORE_SOURCES})
add_library(smodp_trainer STATIC ${SMODP_TRAINER_SOURCES})
target_include_directories(smodp_trainer PUBLIC include PRIVATE src)
target_include_directories(smodp_trainer SYSTEM PRIVATE ${HDF5_INCLUDE_DIRS}
                                                        ${SMODP_OPENCV_INCLUDE})
target_link_libraries(smodp_trainer PUBLIC smodp_trainer_core PRIVATE ${HDF5_C_LIBRARIES}
                                                                      ${SMODP_OPENCV_LIBS})
# loss_curve.png is drawn with OpenCV.
target_compile_definitions(smodp_trainer PRIVATE SMODP_TRAINER_OPENCV=1)

# The parity hook for the PyTorch reference: loss terms and gradients of one batch.
find_package(CLI11 REQUIRED)
add_executable(smodp_trainer_parity tools/smodp_trainer_parity.cc)
target_link_libraries(smodp_trainer_parity PRIVATE smodp_trainer_core CLI11::CLI11)
