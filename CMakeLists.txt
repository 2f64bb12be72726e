cmake_minimum_required(VERSION 3.22)
project(smodp VERSION 0.2.0 LANGUAGES C CXX)
include(GNUInstallDirs)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Parts a small target can leave out. SMODP_RUNTIME_ONLY builds models/ (core), runtime/, the
# SDK library (PolicyRunner, libsmodp.so) and their tests, with no dependency beyond the C++
# standard library and FlatBuffers' headers: the configuration used for cross builds
# (targets/aarch64).
option(SMODP_RUNTIME_ONLY "Build only the runtime, the SDK library and their tests" OFF)
option(SMODP_BUILD_TRAINER "Build the C++ trainer (Eigen)" ON)
option(SMODP_TRAINER_NATIVE "Compile the trainer's matrix products for the build machine's CPU" ON)
option(SMODP_BUILD_SIM "Build the MuJoCo simulated robot" ON)
option(SMODP_WITH_DDS "Build the Cyclone DDS policy node" ON)
option(SMODP_WITH_OPENCV "Build OpenCV image preprocessing and pictures" ON)
option(SMODP_BUILD_TESTS "Build the GoogleTest suites" ON)
option(SMODP_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(SMODP_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(SMODP_ASAN "Build with AddressSanitizer and UBSan (same as SMODP_SANITIZE=address,undefined)"
       OFF)
set(SMODP_SANITIZE "" CACHE STRING
    "Sanitizers for the whole build: address,undefined or thread (docs/reliability.md)")

if(SMODP_RUNTIME_ONLY)
  set(SMODP_BUILD_TRAINER OFF)
  set(SMODP_BUILD_SIM OFF)
  set(SMODP_WITH_DDS OFF)
  set(SMODP_WITH_OPENCV OFF)
  set(SMODP_BUILD_BENCH OFF)
endif()

if(NOT SMODP_WITH_OPENCV)
  set(SMODP_BUILD_SIM OFF)  # the simulator draws its contact sheets with OpenCV
endif()

# Sanitizers apply to everything built, libraries and tests alike (docs/reliability.md,
# "Sanitizers"); a UBSan finding aborts rather than printing a line a passing run would hide.
if(SMODP_ASAN AND SMODP_SANITIZE STREQUAL "")
  set(SMODP_SANITIZE address,undefined)
endif()
if(SMODP_FUZZ)
  # The fuzz build is also the project's ASan+UBSan build, so CI compiles it once for both.
  if(SMODP_SANITIZE STREQUAL "")
    set(SMODP_SANITIZE address,undefined)
  elseif(NOT SMODP_SANITIZE STREQUAL "address,undefined")
    message(FATAL_ERROR "SMODP_FUZZ builds with SMODP_SANITIZE=address,undefined only")
  endif()
  # Every library is instrumented for coverage, so the fuzzers (tests/fuzz) can steer into any
  # parser; only the fuzz targets link libFuzzer's main.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(NOT SMODP_SANITIZE STREQUAL "")
  string(REPLACE "," ";" SMODP_SANITIZERS "${SMODP_SANITIZE}")
  foreach(s ${SMODP_SANITIZERS})
    if(NOT s MATCHES "^(address|undefined|thread)$")
      message(FATAL_ERROR "SMODP_SANITIZE: unknown sanitizer '${s}' (address, undefined, thread)")
    endif()
  endforeach()
  if("thread" IN_LIST SMODP_SANITIZERS AND "address" IN_LIST SMODP_SANITIZERS)
    message(FATAL_ERROR "SMODP_SANITIZE: thread and address cannot be combined")
  endif()
  add_compile_options(-fsanitize=${SMODP_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${SMODP_SANITIZE})
  if("undefined" IN_LIST SMODP_SANITIZERS)
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
endif()

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  add_compile_options(-Wno-format-truncation)  # clang does not know it (the fuzz build)
endif()
set(SMODP_SOURCE_DIR ${CMAKE_CURRENT_SOURCE_DIR})
set(SMODP_TOOL_VERSION ${PROJECT_VERSION})
# smodp/version.h for the C API and the tool (one version for the whole SDK).
set(SMODP_GENERATED_INCLUDE_DIR ${CMAKE_BINARY_DIR}/include)
configure_file(sdk/include/smodp/version.h.in ${SMODP_GENERATED_INCLUDE_DIR}/smodp/version.h @ONLY)

if(SMODP_BUILD_TESTS)
  enable_testing()
  if(CMAKE_CROSSCOMPILING)
    # Debian ships GoogleTest's sources; build them for the target architecture.
    set(INSTALL_GTEST OFF CACHE BOOL "" FORCE)
    add_subdirectory(/usr/src/googletest ${CMAKE_BINARY_DIR}/googletest EXCLUDE_FROM_ALL)
    if(NOT TARGET GTest::gtest)  # GoogleTest 1.11+ defines the namespaced aliases itself
      add_library(GTest::gtest ALIAS gtest)
      add_library(GTest::gtest_main ALIAS gtest_main)
      add_library(GTest::gmock ALIAS gmock)
    endif()
  else()
    find_package(GTest REQUIRED)
  endif()
endif()

if(SMODP_WITH_OPENCV)
  include(cmake/opencv.cmake)
endif()

add_subdirectory(models)
add_subdirectory(runtime)
if(NOT SMODP_RUNTIME_ONLY)
  add_subdirectory(converter)
  if(SMODP_BUILD_TRAINER)
    add_subdirectory(trainer)
  endif()
endif()
# The SDK library (PolicyRunner, libsmodp.so) needs only the runtime, so it is part of the
# runtime-only and cross builds too; its OpenCV and DDS parts follow their options.
add_subdirectory(sdk)
if(NOT SMODP_RUNTIME_ONLY)
  add_subdirectory(targets)
  add_subdirectory(apps)
endif()
if(SMODP_BUILD_TESTS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/tests/CMakeLists.txt)
  add_subdirectory(tests)
endif()
include(cmake/install.cmake)
