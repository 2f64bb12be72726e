# Profiling: the runtime's hooks (runtime only, so these also run in the runtime-only, ASAN and
# aarch64 builds) and the report that `smodp profile` writes.
smodp_add_test(profile_hooks_test profiler_test.cc LIBS smodp_runtime)
smodp_add_test(profile_alloc_test profiler_alloc_test.cc LIBS smodp_runtime)
foreach(t profile_hooks_test profile_alloc_test)
  target_include_directories(${t} PRIVATE ${SMODP_SOURCE_DIR}/tests/runtime)
endforeach()
if(TARGET smodp_profile AND TARGET smodp_converter)
  smodp_add_test(profile_report_test report_test.cc
                 LIBS smodp_profile smodp_converter smodp_models_io smodp::opencv)
endif()
