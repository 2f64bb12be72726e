# The SDK's chunk execution: scheduler and safety limits (no model, no DDS). The allocation
# test replaces malloc and operator new, so it is a binary of its own.
smodp_add_test(smodp_sdk_exec_test scheduler_test.cc limits_test.cc trajectory_test.cc
               LIBS smodp_exec)
smodp_add_test(smodp_sdk_exec_alloc_test exec_alloc_test.cc LIBS smodp_exec)
