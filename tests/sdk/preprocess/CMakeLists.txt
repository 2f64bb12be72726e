if(TARGET smodp_preprocess)
  smodp_add_test(smodp_preprocess_test TIER unit preprocess_test.cc
                 LIBS smodp_preprocess smodp::opencv)
endif()
