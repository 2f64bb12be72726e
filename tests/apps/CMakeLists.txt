# One folder per part under apps/.
smodp_add_test_subdirs()
