# docs/model.md's table of implementations names symbols that exist (model_table_test.py).
find_package(Python3 COMPONENTS Interpreter)
if(Python3_FOUND)
  add_test(NAME docs_model_table
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/model_table_test.py
                   ${SMODP_SOURCE_DIR})
  smodp_test_tier(unit docs_model_table)
endif()
