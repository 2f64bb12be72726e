# The PyTorch reference's tests: Python scripts run with Debian's interpreter, registered
# only where python3-torch imports.
set(SMODP_TORCH_PYTHON /usr/bin/python3)
execute_process(COMMAND ${SMODP_TORCH_PYTHON} -c "import torch, numpy"
                RESULT_VARIABLE SMODP_TORCH_IMPORT OUTPUT_QUIET ERROR_QUIET)
if(NOT SMODP_TORCH_IMPORT EQUAL 0)
  message(STATUS "python3-torch not importable: PyTorch reference tests not registered")
  return()
endif()

set(dir ${CMAKE_CURRENT_SOURCE_DIR})
set(env "PYTHONDONTWRITEBYTECODE=1;OMP_NUM_THREADS=1")
set(smodp_arg)
if(TARGET smodp)
  set(smodp_arg --smodp $<TARGET_FILE:smodp>)
endif()
set(cpp_arg)
if(TARGET smodp_trainer_parity)
  set(cpp_arg --cpp $<TARGET_FILE:smodp_trainer_parity>)
endif()

function(smodp_torch_test name tier script)
  add_test(NAME ${name} COMMAND ${SMODP_TORCH_PYTHON} ${dir}/${script} ${ARGN})
  smodp_test_tier(${tier} ${name})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "${env}" WORKING_DIRECTORY ${dir}
                                          SKIP_RETURN_CODE 77)
  set_property(TEST ${name} APPEND PROPERTY LABELS torch)
endfunction()

smodp_torch_test(torch_reference integration reference_test.py ${smodp_arg})
smodp_torch_test(torch_gradcheck unit gradcheck_test.py)
smodp_torch_test(torch_parity integration parity_test.py ${smodp_arg} ${cpp_arg})
smodp_torch_test(torch_train_ddp integration train_ddp_test.py ${smodp_arg})
smodp_torch_test(torch_stream_data integration stream_data_test.py)
smodp_torch_test(torch_train_stream integration train_stream_test.py)
smodp_torch_test(torch_onnx_export integration onnx_export_test.py ${smodp_arg})
