# Kills and full disks against the real tool (docs/reliability.md, "Faults that lose nothing").
if(NOT (TARGET smodp AND TARGET smodp_trainer AND TARGET smodp_sim))
  return()
endif()
smodp_add_test(faults_test TIER integration SERIAL faults_test.cc LIBS smodp_trainer smodp_models_io)
add_dependencies(faults_test smodp)
target_compile_definitions(faults_test PRIVATE SMODP_CLI="$<TARGET_FILE:smodp>")
