smodp_add_test(models_core_test TIER unit diffusion_test.cc tensors_test.cc LIBS smodp_models_core)
if(NOT SMODP_RUNTIME_ONLY)
  smodp_add_test(models_io_test TIER unit config_json_test.cc safetensors_test.cc checkpoint_test.cc
                 LIBS smodp_models_io)
endif()
