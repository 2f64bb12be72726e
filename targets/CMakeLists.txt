if(SMODP_BUILD_SIM)
  add_subdirectory(sim)
endif()
