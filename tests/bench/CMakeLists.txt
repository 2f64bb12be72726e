# Google Benchmark programs (targets bench_*). Run them on a quiet machine; they are not tests.
if(NOT SMODP_BUILD_BENCH)
  return()
endif()
find_package(benchmark REQUIRED)

add_executable(bench_kernels bench_kernels.cc)
target_link_libraries(bench_kernels PRIVATE smodp_runtime smodp_kernels benchmark::benchmark)
target_include_directories(bench_kernels PRIVATE ${SMODP_SOURCE_DIR}/runtime/src)

if(TARGET smodp_converter)
  add_executable(bench_policy bench_policy.cc)
  target_link_libraries(bench_policy PRIVATE smodp_converter smodp_runtime benchmark::benchmark)
  target_include_directories(bench_policy PRIVATE ${SMODP_SOURCE_DIR}/runtime/src)
endif()

if(TARGET smodp_converter)
  add_executable(bench_profiler bench_profiler.cc)
  target_link_libraries(bench_profiler PRIVATE smodp_converter smodp_runtime benchmark::benchmark)
endif()
