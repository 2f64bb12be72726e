smodp_add_test(smodp_sdk_exec_test TIER unit scheduler_test.cc limits_test.cc trajectory_test.cc
               LIBS smodp_exec)
smodp_add_test(smodp_sdk_exec_alloc_test TIER unit exec_alloc_test.cc LIBS smodp_exec)
