# runtime/: the allocation-free executor. Depends on models/ (core) and the generated schema
# header only; builds with -fno-exceptions -fno-rtti.
# The compute kernels are their own library (standard library only) so their tests and
# benchmarks link them alone; every SIMD path is compiled in through per-function targets.
file(GLOB SMODP_KERNEL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/kernels/*.cc)
add_library(smodp_kernels STATIC ${SMODP_KERNEL_SOURCES})
target_include_directories(smodp_kernels PUBLIC
                           $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
                           PRIVATE src)
target_compile_options(smodp_kernels PRIVATE -fno-exceptions -fno-rtti -ffp-contract=off)
file(GLOB SMODP_RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(smodp_runtime STATIC ${SMODP_RUNTIME_SOURCES})
target_include_directories(smodp_runtime PUBLIC
                           $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
                           PRIVATE src)
find_package(Threads REQUIRED)
# The generated schema header is an implementation detail: no public header includes it.
target_link_libraries(smodp_runtime PUBLIC smodp_models_core smodp_kernels Threads::Threads
                                    PRIVATE $<BUILD_INTERFACE:smodp_schema>)
# Bit-identical kernels need the compiler not to fuse multiplies and adds differently per path.
target_compile_options(smodp_runtime PRIVATE -fno-exceptions -fno-rtti -ffp-contract=off)
