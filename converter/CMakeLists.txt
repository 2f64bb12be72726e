# converter/: checkpoint -> .smodp. Uses the runtime's public API for the memory plan and to
# verify its own output.
find_package(nlohmann_json REQUIRED)
add_library(smodp_converter STATIC src/convert.cc src/quantize.cc src/sha256.cc src/tables.cc
                                   src/describe.cc
                                   src/to_checkpoint.cc)
target_include_directories(smodp_converter PUBLIC include)
target_link_libraries(smodp_converter PUBLIC smodp_models_io smodp_runtime smodp_schema
                                             nlohmann_json::nlohmann_json)
target_compile_definitions(smodp_converter PRIVATE SMODP_TOOL_VERSION="${SMODP_TOOL_VERSION}")
