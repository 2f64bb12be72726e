# Runtime executor tests. policy and alloc tests need only the runtime (they build their
# models in memory), so they also run in the runtime-only, ASAN and aarch64 builds.
smodp_add_test(runtime_policy_test TIER unit policy_test.cc LIBS smodp_runtime)
smodp_add_test(runtime_alloc_test TIER unit alloc_test.cc LIBS smodp_runtime)
target_include_directories(runtime_policy_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
smodp_add_test(runtime_tools_test TIER unit tools_test.cc LIBS smodp_runtime)
smodp_add_test(runtime_conv_test TIER unit conv_test.cc LIBS smodp_runtime)
smodp_add_test(runtime_thread_pool_test TIER unit thread_pool_test.cc LIBS smodp_runtime)
target_include_directories(runtime_thread_pool_test PRIVATE ${SMODP_SOURCE_DIR}/runtime/src)
target_include_directories(runtime_conv_test PRIVATE ${SMODP_SOURCE_DIR}/runtime/src)
if(TARGET smodp_reference)
  smodp_add_test(runtime_parity_test TIER unit parity_test.cc LIBS smodp_reference smodp_runtime)
  if(TARGET smodp_converter)
    target_link_libraries(runtime_parity_test PRIVATE smodp_converter)
    target_compile_definitions(runtime_parity_test PRIVATE SMODP_HAVE_CONVERTER=1)
  endif()
endif()
# The loader, the kernels and the profiler, each in its folder.
smodp_add_test_subdirs()
