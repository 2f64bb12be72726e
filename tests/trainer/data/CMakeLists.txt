# The trainer's pipeline: data, annotations, embeddings, sampler, optimiser, checkpoints,
# and `smodp train` end to end (kill and resume).
if(NOT TARGET smodp_trainer)
  return()
endif()
find_package(HDF5 REQUIRED COMPONENTS C)
smodp_add_test(trainer_data_tests
  fixture.cc test_data.cc test_annotations.cc test_sampler.cc test_optim.cc test_state.cc
  test_train.cc
  LIBS smodp_trainer hdf5::hdf5)
if(TARGET smodp)
  add_dependencies(trainer_data_tests smodp)
  target_compile_definitions(trainer_data_tests PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
  if(TARGET smodp_converter)
    target_compile_definitions(trainer_data_tests PRIVATE SMODP_HAVE_CONVERTER=1)
  endif()
endif()
