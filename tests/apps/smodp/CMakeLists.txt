# `smodp act` and `smodp bench`, run as a user runs them.
if(NOT SMODP_RUNTIME_ONLY AND TARGET smodp)
  smodp_add_test(cli_act_bench_test TIER integration act_bench_test.cc)
  add_dependencies(cli_act_bench_test smodp)
  target_compile_definitions(cli_act_bench_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
endif()
# Every option the docs give a command is in that command's --help.
if(TARGET smodp)
  find_package(Python3 COMPONENTS Interpreter)
  if(Python3_FOUND)
    add_test(NAME cli_docs_options
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/docs_options_test.py
                     $<TARGET_FILE:smodp> ${SMODP_SOURCE_DIR})
    smodp_test_tier(integration cli_docs_options)
  endif()
endif()
# The profiler's report and pictures (apps/smodp/profile).
if(TARGET smodp_profile AND TARGET smodp_converter)
  smodp_add_test(profile_report_test TIER unit profile_report_test.cc
                 LIBS smodp_profile smodp_converter smodp_models_io smodp::opencv)
endif()
