# models/: the contract. smodp_models_core has no dependency beyond the standard library
# (the runtime links it); smodp_models_io adds JSON configs and safetensors checkpoints.

find_program(FLATC flatc REQUIRED)
set(SMODP_GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(SMODP_SCHEMA ${CMAKE_CURRENT_SOURCE_DIR}/schema/smodp_model.fbs)
add_custom_command(
  OUTPUT ${SMODP_GEN_DIR}/smodp/fb/smodp_model_generated.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${SMODP_GEN_DIR}/smodp/fb
  COMMAND ${FLATC} --cpp --scoped-enums -o ${SMODP_GEN_DIR}/smodp/fb ${SMODP_SCHEMA}
  DEPENDS ${SMODP_SCHEMA}
  COMMENT "flatc: generating the .smodp schema header")
add_custom_target(smodp_schema_gen DEPENDS ${SMODP_GEN_DIR}/smodp/fb/smodp_model_generated.h)

# The generated schema header plus FlatBuffers' own headers (header-only use).
add_library(smodp_schema INTERFACE)
add_dependencies(smodp_schema smodp_schema_gen)
target_include_directories(smodp_schema INTERFACE ${SMODP_GEN_DIR})
find_path(FLATBUFFERS_INCLUDE_DIR flatbuffers/flatbuffers.h REQUIRED)
target_include_directories(smodp_schema SYSTEM INTERFACE ${FLATBUFFERS_INCLUDE_DIR})

add_library(smodp_models_core STATIC src/config.cc src/tensors.cc src/diffusion.cc src/crc32c.cc
                                     src/text_encoder.cc)
target_include_directories(smodp_models_core PUBLIC
                           $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)

if(NOT SMODP_RUNTIME_ONLY)
  # The built-in configs are compiled in, so `--config tiny` works from any directory.
  file(GLOB SMODP_CONFIG_FILES ${CMAKE_CURRENT_SOURCE_DIR}/configs/*.json)
  set(SMODP_BUILTIN_H ${CMAKE_CURRENT_BINARY_DIR}/builtin/builtin_configs.h)
  add_custom_command(
    OUTPUT ${SMODP_BUILTIN_H}
    COMMAND ${CMAKE_COMMAND} -DOUT=${SMODP_BUILTIN_H} -DDIR=${CMAKE_CURRENT_SOURCE_DIR}/configs
            -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_configs.cmake
    DEPENDS ${SMODP_CONFIG_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_configs.cmake
    COMMENT "Embedding built-in configs")
  find_package(nlohmann_json REQUIRED)
  add_library(smodp_models_io STATIC src/config_json.cc src/safetensors.cc src/checkpoint.cc
                                     src/atomic_file.cc
                                     ${SMODP_BUILTIN_H})
  target_include_directories(smodp_models_io PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/builtin)
  target_link_libraries(smodp_models_io PUBLIC smodp_models_core nlohmann_json::nlohmann_json)
endif()
