if(TARGET smodp_sim)
  smodp_add_test(sim_test TIER integration sim_test.cc LIBS smodp_sim)
  smodp_add_test(sim_bimanual_test TIER integration bimanual_test.cc LIBS smodp_sim)
  # collect -> the trainer's ALOHA reader, and eval of a random 14-D model, through `smodp`.
  if(TARGET smodp_trainer AND TARGET smodp)
    smodp_add_test(sim_bimanual_pipeline_test TIER integration bimanual_pipeline_test.cc
                   LIBS smodp_sim smodp_trainer smodp_models_io)
    add_dependencies(sim_bimanual_pipeline_test smodp)
    target_compile_definitions(sim_bimanual_pipeline_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
    # Every model in targets/sim/policies verifies and runs closed loop on its robot.
    smodp_add_test(sim_shipped_policies_test TIER integration shipped_policies_test.cc)
    add_dependencies(sim_shipped_policies_test smodp)
    target_compile_definitions(sim_shipped_policies_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
  endif()
endif()
