# End to end on the simulated robot, both demos at a size that only checks that everything
# connects: the shipped model -> transfer with frozen experts -> profile; and demonstrations ->
# training -> int8 conversion -> closed-loop episodes.
if(TARGET smodp AND SMODP_BUILD_SIM AND SMODP_BUILD_TRAINER)
  add_test(NAME e2e_demo_quick
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/demo_quick_test.sh $<TARGET_FILE:smodp>
                   ${CMAKE_CURRENT_BINARY_DIR}/demo_quick ${SMODP_SOURCE_DIR})
  smodp_test_tier(e2e e2e_demo_quick)
endif()
