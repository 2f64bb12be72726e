# The layering of docs/architecture.md, checked on the sources.
add_test(NAME architecture_includes
         COMMAND ${CMAKE_COMMAND} -DROOT=${SMODP_SOURCE_DIR} -P
                 ${CMAKE_CURRENT_SOURCE_DIR}/check_includes.cmake)
smodp_test_tier(unit architecture_includes)
# Every test has one tier label and that tier's timeout (tiers_test.py).
find_package(Python3 COMPONENTS Interpreter)
if(Python3_FOUND)
  add_test(NAME architecture_test_tiers
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/tiers_test.py
                   ${CMAKE_CTEST_COMMAND} ${CMAKE_BINARY_DIR} ${SMODP_TIMEOUT_unit}
                   ${SMODP_TIMEOUT_integration} ${SMODP_TIMEOUT_e2e})
  smodp_test_tier(unit architecture_test_tiers)
endif()
