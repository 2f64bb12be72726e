# The profiler's hooks in act() (runtime/src/profiler.cc); the report is tests/apps/smodp.
smodp_add_test(profile_hooks_test TIER unit profiler_test.cc LIBS smodp_runtime)
smodp_add_test(profile_alloc_test TIER unit profiler_alloc_test.cc LIBS smodp_runtime)
foreach(t profile_hooks_test profile_alloc_test)
  target_include_directories(${t} PRIVATE ${SMODP_TESTS_DIR}/runtime)  # test_model.h
endforeach()
