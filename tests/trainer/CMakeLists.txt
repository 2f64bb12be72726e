if(TARGET smodp_trainer_core)
  smodp_add_test(trainer_ops_test TIER unit ops_grad_test.cc LIBS smodp_trainer_core)
  smodp_add_test(trainer_model_test TIER unit model_grad_test.cc LIBS smodp_trainer_core)
  smodp_add_test(trainer_parity_tool_test TIER integration parity_tool_test.cc LIBS smodp_trainer_core)
  target_compile_definitions(trainer_parity_tool_test
                             PRIVATE SMODP_PARITY_TOOL="$<TARGET_FILE:smodp_trainer_parity>")
  add_dependencies(trainer_parity_tool_test smodp_trainer_parity)
  smodp_add_test(trainer_runtime_test TIER unit trainer_runtime_test.cc LIBS smodp_trainer_core smodp_runtime)
endif()
# The data pipeline and training loop (data/), the PyTorch reference (torch/).
smodp_add_test_subdirs()
