# libFuzzer targets, only with -DSMODP_FUZZ=ON and clang (docs/format.md §5). The runtime
# and models core are instrumented for coverage so the fuzzer can steer into the loader.
if(SMODP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SMODP_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++)")
  endif()
  foreach(lib smodp_runtime smodp_models_core)
    target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link,address,undefined)
  endforeach()
  add_executable(fuzz_loader fuzz_loader.cc)
  target_compile_options(fuzz_loader PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_loader PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_loader PRIVATE smodp_runtime)

  add_executable(fuzz_seed fuzz_seed.cc ${CMAKE_CURRENT_SOURCE_DIR}/../loader/test_model.cc)
  target_include_directories(fuzz_seed PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../loader)
  target_link_options(fuzz_seed PRIVATE -fsanitize=address,undefined)
  target_link_libraries(fuzz_seed PRIVATE smodp_runtime)
endif()
