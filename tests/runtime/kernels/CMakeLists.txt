smodp_add_test(kernels_test TIER unit dispatch_test.cc quantize_test.cc linear_i8_test.cc linear_i4_test.cc linear_f32_test.cc
               LIBS smodp_kernels)
# The kernels' internal header lives in the runtime's private sources.
target_include_directories(kernels_test PRIVATE ${SMODP_SOURCE_DIR}/runtime/src)
# The tests write out the kernels' float expressions; they must round them the same way.
target_compile_options(kernels_test PRIVATE -ffp-contract=off)
