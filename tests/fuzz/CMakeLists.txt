# libFuzzer targets, only with -DSMODP_FUZZ=ON and clang (docs/reliability.md): one per parser
# of untrusted input. The top-level CMakeLists instruments every library for coverage with
# ASan and UBSan; a UBSan finding aborts, so the fuzzer reports it as a crash. The seed
# corpora are in corpus/<target>/ and crash inputs found and fixed in regressions/<target>/;
# tests/fuzz/run.sh runs them all for a bounded time.
if(SMODP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SMODP_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++)")
  endif()
  function(smodp_add_fuzzer name)
    cmake_parse_arguments(F "" "" "LIBS;INCLUDES" ${ARGN})
    add_executable(${name} ${F_UNPARSED_ARGUMENTS})
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(${name} PRIVATE ${F_LIBS})
    target_include_directories(${name} PRIVATE ${F_INCLUDES})
  endfunction()
  set(src ${SMODP_SOURCE_DIR})

  smodp_add_fuzzer(fuzz_loader fuzz_loader.cc LIBS smodp_runtime)
  # Writes the valid seed model for fuzz_loader's corpus (docs/format.md §5).
  add_executable(fuzz_seed fuzz_seed.cc ${SMODP_TESTS_DIR}/runtime/loader/test_model.cc)
  target_include_directories(fuzz_seed PRIVATE ${SMODP_TESTS_DIR}/runtime/loader)
  target_link_libraries(fuzz_seed PRIVATE smodp_runtime smodp_schema)

  if(TARGET smodp_models_io)
    smodp_add_fuzzer(fuzz_safetensors fuzz_safetensors.cc LIBS smodp_models_io)
    smodp_add_fuzzer(fuzz_config fuzz_config.cc LIBS smodp_models_io)
  endif()
  # The node's checks and the preprocessing, compiled here from the node's own sources so
  # the fuzz build needs no DDS.
  if(TARGET smodp_preprocess)
    smodp_add_fuzzer(fuzz_node_checks fuzz_node_checks.cc ${src}/sdk/src/dds/node_checks.cc
                     LIBS smodp_preprocess smodp_models_core smodp::opencv
                     INCLUDES ${src}/sdk/src/dds/include)
  endif()
  find_package(HDF5 COMPONENTS C)
  if(TARGET smodp_models_io AND HDF5_FOUND)
    smodp_add_fuzzer(fuzz_annotations fuzz_annotations.cc ${src}/trainer/src/data/annotations.cc
                     LIBS smodp_models_io INCLUDES ${src}/trainer/include)
    smodp_add_fuzzer(fuzz_hdf5_demos fuzz_hdf5_demos.cc ${src}/trainer/src/data/hdf5_demos.cc
                     LIBS smodp_models_io ${HDF5_C_LIBRARIES}
                     INCLUDES ${src}/trainer/include ${HDF5_INCLUDE_DIRS})
    # The annotator's answer parser and its helpers (answer.cc and the pure part of tools.cc
    # would pull in OpenCV and curl; answer.cc alone needs only JSON).
    smodp_add_fuzzer(fuzz_answer fuzz_answer.cc ${src}/apps/annotate/src/answer.cc
                     LIBS smodp_models_io
                     INCLUDES ${src}/apps/annotate/include ${src}/apps/annotate/src)
  endif()
endif()
