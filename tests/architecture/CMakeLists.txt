# The layering of docs/architecture.md, checked on the sources.
add_test(NAME architecture_includes
         COMMAND ${CMAKE_COMMAND} -DROOT=${SMODP_SOURCE_DIR} -P
                 ${CMAKE_CURRENT_SOURCE_DIR}/check_includes.cmake)
