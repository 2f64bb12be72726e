# `smodp act` and `smodp bench`, run as a user runs them.
if(NOT SMODP_RUNTIME_ONLY AND TARGET smodp)
  smodp_add_test(cli_act_bench_test act_bench_test.cc)
  add_dependencies(cli_act_bench_test smodp)
  target_compile_definitions(cli_act_bench_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
endif()
