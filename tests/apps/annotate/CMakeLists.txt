if(NOT TARGET smodp_annotate)
  return()
endif()
find_package(HDF5 REQUIRED COMPONENTS C)

smodp_add_test(annotate_answer_test TIER unit answer_test.cc LIBS smodp_annotate)
target_include_directories(annotate_answer_test PRIVATE ${SMODP_SOURCE_DIR}/apps/annotate/src)
smodp_add_test(annotate_server_test TIER integration annotate_server_test.cc fixture.cc LIBS smodp_annotate
               ${HDF5_C_LIBRARIES})
target_include_directories(annotate_server_test SYSTEM PRIVATE ${HDF5_INCLUDE_DIRS})
# With the trainer built, the annotator's output is also read by the trainer's own reader.
if(TARGET smodp_trainer)
  target_link_libraries(annotate_server_test PRIVATE smodp_trainer)
  target_compile_definitions(annotate_server_test PRIVATE SMODP_TEST_WITH_TRAINER=1)
endif()
smodp_add_test(annotate_embed_test TIER integration embed_test.cc fixture.cc LIBS smodp_annotate smodp_models_io
               ${HDF5_C_LIBRARIES})
target_include_directories(annotate_embed_test SYSTEM PRIVATE ${HDF5_INCLUDE_DIRS})
if(TARGET smodp_trainer)
  target_link_libraries(annotate_embed_test PRIVATE smodp_trainer)
  target_compile_definitions(annotate_embed_test PRIVATE SMODP_TEST_WITH_TRAINER=1)
endif()
