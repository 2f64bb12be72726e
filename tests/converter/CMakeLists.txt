if(NOT SMODP_RUNTIME_ONLY AND TARGET smodp_converter)
  smodp_add_test(converter_test convert_test.cc quantize_test.cc tables_test.cc docs_test.cc
                 cli_test.cc LIBS smodp_converter)
  target_compile_definitions(converter_test
                             PRIVATE SMODP_TOOL_VERSION_FOR_TESTS="${SMODP_TOOL_VERSION}")
  if(TARGET smodp)
    # The CLI tests run the real `smodp` binary.
    add_dependencies(converter_test smodp)
    target_compile_definitions(converter_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
  endif()
endif()
