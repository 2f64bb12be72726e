# One folder per part under targets/.
smodp_add_test_subdirs()
