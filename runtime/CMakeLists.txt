# runtime/: the allocation-free executor. Depends on models/ (core) and the generated schema
# header only; builds with -fno-exceptions -fno-rtti.
# The compute kernels are their own library (standard library only) so their tests and
# benchmarks link them alone; every SIMD path is compiled in through per-function targets.
file(GLOB SMODP_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/kernels/*.cc)
add_library(smodp_kernels STATIC ${SMODP_KERNEL_SOURCES})
target_include_directories(smodp_kernels PUBLIC include PRIVATE src)
target_compile_options(smodp_kernels PRIVATE -fno-exceptions -fno-rtti -ffp-contract=off)
file(GLOB SMODP_RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(smodp_runtime STATIC ${SMODP_RUNTIME_SOURCES})
target_include_directories(smodp_runtime PUBLIC include PRIVATE src)
find_package(Threads REQUIRED)
target_link_libraries(smodp_runtime PUBLIC smodp_models_core smodp_schema smodp_kernels Threads::Threads)
# Bit-identical kernels need the compiler not to fuse multiplies and adds differently per path.
target_compile_options(smodp_runtime PRIVATE -fno-exceptions -fno-rtti -ffp-contract=off)
