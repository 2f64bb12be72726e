if(TARGET smodp_sim)
  smodp_add_test(sim_test sim_test.cc LIBS smodp_sim)
endif()
