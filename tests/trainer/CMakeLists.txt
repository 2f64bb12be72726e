if(TARGET smodp_trainer_core)
  smodp_add_test(trainer_ops_test ops_grad_test.cc LIBS smodp_trainer_core)
  smodp_add_test(trainer_model_test model_grad_test.cc LIBS smodp_trainer_core)
endif()
