# sdk/: the public C++/C API around the runtime, integrations, and the `smodp` tool.
find_package(CLI11 REQUIRED)
add_subdirectory(src/annotate)

# The public C++ API (include/smodp/sdk): model mapping, arena and policy in one object.
file(GLOB SMODP_SDK_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/api/*.cc)
add_library(smodp_sdk STATIC ${SMODP_SDK_SOURCES})
target_include_directories(smodp_sdk PUBLIC include)
target_link_libraries(smodp_sdk PUBLIC smodp_runtime)

# Commands are one file each (src/cli/cmd_*.cc); commands.cc lists them.
file(GLOB SMODP_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/cli/*.cc)
add_executable(smodp ${SMODP_CLI_SOURCES})
target_compile_definitions(smodp PRIVATE SMODP_TOOL_VERSION="${SMODP_TOOL_VERSION}")
target_link_libraries(smodp PRIVATE smodp_models_io smodp_sdk smodp_runtime CLI11::CLI11)
if(SMODP_BUILD_SIM)
  target_link_libraries(smodp PRIVATE smodp_sim)
  target_compile_definitions(smodp PRIVATE SMODP_HAVE_SIM=1)
endif()
foreach(lib smodp_converter smodp_trainer smodp_annotate)
  if(TARGET ${lib})
    target_link_libraries(smodp PRIVATE ${lib})
  endif()
endforeach()
