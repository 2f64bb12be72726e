# Policy node, preprocessing and simulated robot over DDS. Loopback only: every test sets
# CYCLONEDDS_URI to sdk/config/cyclonedds.xml and uses its own domain.
if(TARGET smodp_dds)
  smodp_add_test(smodp_dds_checks_test TIER unit checks_test.cc LIBS smodp_dds)
endif()
if(TARGET smodp_dds AND TARGET smodp)
  # SERIAL: NodeTest.BurstOfBadInput... asserts a send rate (over 1000 samples in 2 s), which
  # the PyTorch DDP test running beside it on 2 cores pushed below the bound.
  smodp_add_test(smodp_dds_node_test TIER integration SERIAL node_test.cc dds_harness.cc
                 LIBS smodp_dds smodp_sdk smodp_models_io)
  target_compile_definitions(smodp_dds_node_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>"
                                                         SMODP_SOURCE_DIR="${SMODP_SOURCE_DIR}")
  add_dependencies(smodp_dds_node_test smodp)
  smodp_add_test(smodp_dds_limits_test TIER integration node_limits_test.cc dds_harness.cc
                 LIBS smodp_dds smodp_sdk smodp_models_io)
  target_compile_definitions(smodp_dds_limits_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
  add_dependencies(smodp_dds_limits_test smodp)
  if(TARGET smodp_sim_dds)
    smodp_add_test(smodp_dds_realtime_test TIER integration SERIAL realtime_test.cc dds_harness.cc
                   LIBS smodp_sim_dds smodp_sim smodp_dds smodp_sdk smodp_models_io)
    target_compile_definitions(smodp_dds_realtime_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
    add_dependencies(smodp_dds_realtime_test smodp)
    smodp_add_test(smodp_dds_eval_test TIER integration SERIAL eval_test.cc dds_harness.cc
                   LIBS smodp_sim_dds smodp_sim smodp_dds smodp_sdk smodp_models_io)
    target_compile_definitions(smodp_dds_eval_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>"
                                                           SMODP_SOURCE_DIR="${SMODP_SOURCE_DIR}")
    target_include_directories(smodp_dds_eval_test PRIVATE ${SMODP_SOURCE_DIR}/targets/sim/src)
    add_dependencies(smodp_dds_eval_test smodp)
  endif()
endif()
