# The C API compiled and run as C. The model is made by `smodp init` + `smodp convert`
# (tiny config, random weights) in a fixture test.
if(TARGET smodp_c)
  add_test(NAME smodp_capi_exports
           COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/check_exports.sh $<TARGET_FILE:smodp_c>
                   ${CMAKE_NM} ${CMAKE_READELF})
  # Limits and scheduler through the C API: no model needed.
  add_executable(smodp_capi_exec_test capi_exec_test.c)
  set_source_files_properties(capi_exec_test.c PROPERTIES LANGUAGE C)
  target_link_libraries(smodp_capi_exec_test PRIVATE smodp_c m)
  set_target_properties(smodp_capi_exec_test PROPERTIES LINKER_LANGUAGE CXX C_STANDARD 11)
  add_test(NAME smodp_capi_exec_test COMMAND smodp_capi_exec_test)
  smodp_test_tier(unit smodp_capi_exports smodp_capi_exec_test)
endif()
if(TARGET smodp_c AND TARGET smodp)
  add_executable(smodp_capi_test capi_test.c)
  set_source_files_properties(capi_test.c PROPERTIES LANGUAGE C)
  target_link_libraries(smodp_capi_test PRIVATE smodp_c m)
  set_target_properties(smodp_capi_test PROPERTIES LINKER_LANGUAGE CXX C_STANDARD 11)
  set(CAPI_DIR ${CMAKE_CURRENT_BINARY_DIR}/capi_model)
  add_test(NAME smodp_capi_model
           COMMAND sh -c "mkdir -p ${CAPI_DIR} && printf '[{\"name\":\"pick\",\"instruction\":\"pick up the red cube\"}]' > ${CAPI_DIR}/tasks.json && $<TARGET_FILE:smodp> init --config tiny -o ${CAPI_DIR}/tiny.safetensors && $<TARGET_FILE:smodp> convert ${CAPI_DIR}/tiny.safetensors -o ${CAPI_DIR}/tiny.smodp --tasks ${CAPI_DIR}/tasks.json")
  set_tests_properties(smodp_capi_model PROPERTIES FIXTURES_SETUP capi_model)
  add_test(NAME smodp_capi_test COMMAND smodp_capi_test ${CAPI_DIR}/tiny.smodp pick)
  set_tests_properties(smodp_capi_test PROPERTIES FIXTURES_REQUIRED capi_model)
  smodp_test_tier(integration smodp_capi_model smodp_capi_test)
endif()
# Without the tool (runtime-only and cross builds) the same test runs on the shipped model.
if(TARGET smodp_c AND NOT TARGET smodp)
  add_executable(smodp_capi_test capi_test.c)
  target_link_libraries(smodp_capi_test PRIVATE smodp_c m)
  set_target_properties(smodp_capi_test PROPERTIES LINKER_LANGUAGE CXX C_STANDARD 11)
  add_test(NAME smodp_capi_test
           COMMAND smodp_capi_test ${SMODP_SOURCE_DIR}/targets/sim/policies/edge_multi.smodp
                   blue_can_on_pink_plate_demo)
  smodp_test_tier(integration smodp_capi_test)
endif()
