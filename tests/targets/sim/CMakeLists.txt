if(TARGET smodp_sim)
  smodp_add_test(sim_test TIER integration sim_test.cc LIBS smodp_sim)
endif()
