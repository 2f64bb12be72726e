# GoogleTest suites, one folder per part. smodp_add_test(name sources... LIBS libs...)
include(GoogleTest)
set(SMODP_TESTS_DIR ${CMAKE_CURRENT_SOURCE_DIR})
# SERIAL: the test measures timing or memory of real processes, so ctest runs it alone.
function(smodp_add_test name)
  cmake_parse_arguments(T "SERIAL" "" "LIBS" ${ARGN})
  add_executable(${name} ${T_UNPARSED_ARGUMENTS})
  # smodp_schema: tests build and corrupt model files through the generated schema, which the
  # runtime keeps private.
  target_link_libraries(${name} PRIVATE ${T_LIBS} smodp_schema GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${SMODP_TESTS_DIR})  # common/ helpers
  target_compile_definitions(${name} PRIVATE SMODP_SOURCE_DIR="${SMODP_SOURCE_DIR}")
  # Tests recompute runtime results bit for bit (de-normalisation, epilogues), so they must not
  # fuse multiplies and adds where the runtime does not (aarch64 GCC contracts by default).
  target_compile_options(${name} PRIVATE -ffp-contract=off)
  if(T_SERIAL)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900 RUN_SERIAL TRUE)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900)
  endif()
endfunction()

file(GLOB SMODP_TEST_DIRS LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${SMODP_TEST_DIRS})
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
