# One folder per part of sdk/: exec (scheduler, limits, trajectory), preprocess, dds, capi.
smodp_add_test_subdirs()
