# End to end on the simulated robot: demonstrations -> training -> int8 conversion ->
# closed-loop episodes, at a size that only checks that everything connects.
if(TARGET smodp AND SMODP_BUILD_SIM AND SMODP_BUILD_TRAINER)
  add_test(NAME e2e_demo_quick
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/demo_quick.sh $<TARGET_FILE:smodp>
                   ${CMAKE_CURRENT_BINARY_DIR}/demo_quick)
  set_tests_properties(e2e_demo_quick PROPERTIES TIMEOUT 900)
endif()
