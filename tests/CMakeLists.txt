# GoogleTest suites in folders that mirror the source tree (tests/runtime/loader tests
# runtime/src/loader*, tests/sdk/dds tests sdk/src/dds, ...). Every test carries one tier label,
# with that tier's timeout (README.md, "Developing"):
#   unit         in-process, no subprocess, no timing; the whole tier runs in about a minute;
#   integration  runs the `smodp` tool or other processes, models written to disk, the DDS node;
#   e2e          whole pipelines on the simulated robot;
# and `serial` besides when ctest must run it alone (it measures the timing or memory of real
# processes). smodp_add_test(name TIER tier [SERIAL] sources... LIBS libs...)
include(GoogleTest)
set(SMODP_TESTS_DIR ${CMAKE_CURRENT_SOURCE_DIR})
set(SMODP_TIMEOUT_unit 120)
set(SMODP_TIMEOUT_integration 900)
set(SMODP_TIMEOUT_e2e 1800)
# Under an emulator (the aarch64 build's tests run in qemu) every test runs many times slower,
# more so beside other work: the tiers keep their ratios, not their seconds.
if(CMAKE_CROSSCOMPILING_EMULATOR)
  foreach(tier unit integration e2e)
    math(EXPR SMODP_TIMEOUT_${tier} "${SMODP_TIMEOUT_${tier}} * 10")
  endforeach()
endif()

# The labels and timeout of a tier for tests registered with add_test.
function(smodp_test_tier tier)
  cmake_parse_arguments(T "SERIAL" "" "" ${ARGN})
  if(NOT DEFINED SMODP_TIMEOUT_${tier})
    message(FATAL_ERROR "unknown test tier '${tier}' for ${T_UNPARSED_ARGUMENTS}")
  endif()
  set(labels ${tier})
  if(T_SERIAL)
    list(APPEND labels serial)
  endif()
  set_tests_properties(${T_UNPARSED_ARGUMENTS} PROPERTIES LABELS "${labels}"
                                                          TIMEOUT ${SMODP_TIMEOUT_${tier}})
  if(T_SERIAL)
    set_tests_properties(${T_UNPARSED_ARGUMENTS} PROPERTIES RUN_SERIAL TRUE)
  endif()
endfunction()

function(smodp_add_test name)
  cmake_parse_arguments(T "SERIAL" "TIER" "LIBS" ${ARGN})
  if(NOT DEFINED SMODP_TIMEOUT_${T_TIER})
    message(FATAL_ERROR "smodp_add_test(${name}): TIER unit, integration or e2e")
  endif()
  add_executable(${name} ${T_UNPARSED_ARGUMENTS})
  # smodp_schema: tests build and corrupt model files through the generated schema, which the
  # runtime keeps private.
  target_link_libraries(${name} PRIVATE ${T_LIBS} smodp_schema GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${SMODP_TESTS_DIR})  # common/ helpers
  target_compile_definitions(${name} PRIVATE SMODP_SOURCE_DIR="${SMODP_SOURCE_DIR}")
  # Tests recompute runtime results bit for bit (de-normalisation, epilogues), so they must not
  # fuse multiplies and adds where the runtime does not (aarch64 GCC contracts by default).
  target_compile_options(${name} PRIVATE -ffp-contract=off)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120)
  # The tier is set by a script ctest reads after the discovered tests: gtest_discover_tests'
  # PROPERTIES would split a list of labels ("integration;serial") into separate arguments.
  set(props "LABELS \"${T_TIER}")
  if(T_SERIAL)
    string(APPEND props ";serial\" RUN_SERIAL TRUE")
  else()
    string(APPEND props "\"")
  endif()
  set(tier_file ${CMAKE_CURRENT_BINARY_DIR}/${name}_tier.cmake)
  file(WRITE ${tier_file}
       "if(${name}_TESTS)\n"
       "  set_tests_properties(\${${name}_TESTS} PROPERTIES ${props} TIMEOUT "
       "${SMODP_TIMEOUT_${T_TIER}})\n"
       "endif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${tier_file})
endfunction()

# Adds every subfolder of the calling folder that has a CMakeLists.txt, in name order.
function(smodp_add_test_subdirs)
  file(GLOB dirs LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
  foreach(dir ${dirs})
    if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
      add_subdirectory(${dir})
    endif()
  endforeach()
endfunction()

# The oracle first: the runtime's parity tests link it if it exists.
add_subdirectory(reference)
file(GLOB SMODP_TEST_DIRS LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${SMODP_TEST_DIRS})
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt AND NOT dir STREQUAL
                                                                 "${CMAKE_CURRENT_SOURCE_DIR}/reference")
    add_subdirectory(${dir})
  endif()
endforeach()
