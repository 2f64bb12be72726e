# Loader tests build in every configuration (also runtime-only, ASAN and aarch64): they make
# their model files with test_model.cc, straight from the schema, not with the converter.
smodp_add_test(loader_test TIER unit loader_test.cc corruption_test.cc test_model.cc LIBS smodp_runtime)
