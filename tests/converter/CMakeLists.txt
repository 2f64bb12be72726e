if(NOT SMODP_RUNTIME_ONLY AND TARGET smodp_converter)
  smodp_add_test(converter_test TIER unit convert_test.cc quantize_test.cc tables_test.cc
                 docs_test.cc LIBS smodp_converter)
  target_compile_definitions(converter_test
                             PRIVATE SMODP_TOOL_VERSION_FOR_TESTS="${SMODP_TOOL_VERSION}")
  if(TARGET smodp)
    # The CLI tests run the real `smodp` binary: a subprocess, so the integration tier.
    smodp_add_test(converter_cli_test TIER integration cli_test.cc LIBS smodp_converter)
    add_dependencies(converter_cli_test smodp)
    target_compile_definitions(converter_cli_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
  endif()
endif()
