# The trainer's pipeline: data, annotations, embeddings, sampler, optimiser, checkpoints,
# and `smodp train` end to end (kill and resume).
if(NOT TARGET smodp_trainer)
  return()
endif()
find_package(HDF5 REQUIRED COMPONENTS C)
smodp_add_test(trainer_data_test TIER unit
  fixture.cc data_test.cc annotations_test.cc sampler_test.cc optim_test.cc state_test.cc
  LIBS smodp_trainer hdf5::hdf5)
target_include_directories(trainer_data_test PRIVATE ${SMODP_SOURCE_DIR}/trainer/src)
# Whole training runs, one of them a `smodp train` subprocess killed and resumed: integration.
smodp_add_test(trainer_train_test TIER integration fixture.cc train_test.cc
               LIBS smodp_trainer hdf5::hdf5)
if(TARGET smodp)
  add_dependencies(trainer_train_test smodp)
  target_compile_definitions(trainer_train_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
  if(TARGET smodp_converter)
    target_compile_definitions(trainer_train_test PRIVATE SMODP_HAVE_CONVERTER=1)
  endif()
endif()
