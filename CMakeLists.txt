cmake_minimum_required(VERSION 3.20)
project(ulsph VERSION 0.1.0 LANGUAGES CXX)

set(ULSPH_ISA native CACHE STRING
  "Instruction set the libraries are compiled for: native (the build machine's), x86-64-v2, x86-64-v3, x86-64-v4 (AVX-512) or generic (the compiler's default)")
set_property(CACHE ULSPH_ISA PROPERTY STRINGS native x86-64-v2 x86-64-v3 x86-64-v4 generic)
option(ULSPH_BUILD_TESTS "Build the test suite" ${PROJECT_IS_TOP_LEVEL})
option(ULSPH_BUILD_BENCH "Build the benchmarks" ${PROJECT_IS_TOP_LEVEL})
option(ULSPH_BUILD_APP "Build the ulsph command-line program" ${PROJECT_IS_TOP_LEVEL})

if(PROJECT_IS_TOP_LEVEL AND NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

# ULSPH_ISA -> compile options of the libraries (target properties only, never global flags).
# ULSPH_NATIVE (earlier builds) was ON/OFF: OFF meant the compiler's default.
if(DEFINED CACHE{ULSPH_NATIVE})
  if(NOT ULSPH_NATIVE AND ULSPH_ISA STREQUAL "native")
    set_property(CACHE ULSPH_ISA PROPERTY VALUE generic)
  endif()
  message(WARNING "ULSPH_NATIVE is replaced by ULSPH_ISA (now '${ULSPH_ISA}'); dropping ULSPH_NATIVE from the cache")
  unset(ULSPH_NATIVE CACHE)
endif()
set(ulsph_isa_values native x86-64-v2 x86-64-v3 x86-64-v4 generic)
if(NOT ULSPH_ISA IN_LIST ulsph_isa_values)
  message(FATAL_ERROR "ULSPH_ISA is '${ULSPH_ISA}': expected one of native, x86-64-v2, x86-64-v3, x86-64-v4, generic "
    "(a portable package: -DULSPH_ISA=x86-64-v3 runs on every x86-64 CPU with AVX2 and FMA)")
endif()
set(ULSPH_ISA_FLAGS "")
set(ULSPH_ISA_DESCRIPTION "${ULSPH_ISA}")
if(ULSPH_ISA STREQUAL "native")
  set(ULSPH_ISA_FLAGS -march=native)
  # Name what 'native' was on this machine, so that results can say which ISA they used.
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -march=native -Q --help=target
    OUTPUT_VARIABLE ulsph_target_help ERROR_QUIET RESULT_VARIABLE ulsph_target_status)
  if(ulsph_target_status EQUAL 0 AND ulsph_target_help MATCHES "-march=[ \t]*([A-Za-z0-9_.-]+)")
    set(ULSPH_ISA_DESCRIPTION "native (${CMAKE_MATCH_1})")
  endif()
elseif(ULSPH_ISA MATCHES "^x86-64-v")
  if(NOT CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
    message(FATAL_ERROR "ULSPH_ISA is '${ULSPH_ISA}', an x86-64 level, but the target processor is "
      "'${CMAKE_SYSTEM_PROCESSOR}': use native or generic")
  endif()
  set(ULSPH_ISA_FLAGS -march=${ULSPH_ISA})
endif()
message(STATUS "ulsph: instruction set ${ULSPH_ISA_DESCRIPTION}")


find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# Debian's xsimd 8 lists a plain 'xtl' link dependency: find xtl first so the target exists.
find_package(xtl CONFIG REQUIRED)
find_package(xsimd CONFIG REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(ZLIB REQUIRED)

# Warnings for our own targets only; never leaks into a host project.
add_library(ulsph_warnings INTERFACE)
# GCC 12 reports false maybe-uninitialized warnings inside Eigen's AVX-512 code.
target_compile_options(ulsph_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-maybe-uninitialized)

configure_file(cmake/config.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/ulsph/config.hpp @ONLY)

# Hot code is compiled in the libraries, so the host's flags do not decide the engine's speed.
# The libraries' optimization in Release and RelWithDebInfo builds. tools/build --sanitize sets
# -O1 (and CMAKE_CXX_FLAGS_RELEASE to -O1): AddressSanitizer's recommended level, and it halves
# the sanitizer build's compile time, the longest part of CI.
set(ULSPH_LIBRARY_OPTIMIZATION "-O3" CACHE STRING "optimization flag of the ulsph libraries in Release builds")
function(ulsph_library_options target)
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_compile_features(${target} PUBLIC cxx_std_20)
  target_link_libraries(${target} PRIVATE $<BUILD_INTERFACE:ulsph_warnings>)
  target_compile_options(${target} PRIVATE $<$<CONFIG:Release,RelWithDebInfo>:${ULSPH_LIBRARY_OPTIMIZATION}> ${ULSPH_ISA_FLAGS})
endfunction()

# ulsph::engine: particles, neighbours, stages, solver. Its public interface needs Eigen and
# Threads only (xsimd is header-only and used inside kernels/src/correction.cpp, stencil.cpp and stress.cpp alone).
add_library(ulsph_engine
  engine/src/fields.cpp
  engine/src/thread_pool.cpp
  engine/src/exact_sum.cpp
  engine/src/neighbours.cpp
  engine/src/settings.cpp
  engine/src/pipeline.cpp
  engine/src/exchanges.cpp
  engine/src/stages.cpp
  engine/src/kernel_correction.cpp
  engine/src/reference_update.cpp
  engine/src/stabilized_stages.cpp
  engine/src/quadratic_stages.cpp
  engine/src/filtered_reference.cpp
  engine/src/contact.cpp
  engine/src/body.cpp
  engine/src/formulation.cpp
  engine/src/time_step.cpp
  engine/src/diagnostics.cpp
  engine/src/updates.cpp
  engine/src/lattice.cpp
  engine/src/lattice_stages.cpp
  engine/src/solver.cpp
  engine/src/hourglass_stages.cpp
  kernels/src/total_lagrangian.cpp
  kernels/src/stress.cpp
  kernels/src/hourglass.cpp
  kernels/src/stabilized.cpp
  kernels/src/correction.cpp
  kernels/src/quadratic.cpp
  kernels/src/mode_indicator.cpp
  kernels/src/reference_filter.cpp
  kernels/src/stencil.cpp
  kernels/src/stabilized_stencil.cpp
)
add_library(ulsph::engine ALIAS ulsph_engine)
set_target_properties(ulsph_engine PROPERTIES EXPORT_NAME engine OUTPUT_NAME ulsph)
ulsph_library_options(ulsph_engine)
target_include_directories(ulsph_engine PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/engine/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/kernels/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ulsph_engine PUBLIC Eigen3::Eigen Threads::Threads PRIVATE $<BUILD_INTERFACE:xsimd>)
# The corrections' scalar reference (KernelCorrection's simd = false path): built in, not installed.
target_include_directories(ulsph_engine PRIVATE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/kernels/reference>)
# The SIMD and scalar distance tests must round alike (see the file's head): no fused multiply-add.
set_source_files_properties(engine/src/neighbours.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
# GCC 12 reports its own _mm512_undefined_epi32 as uninitialized where xsimd's log shifts 64-bit lanes.
set_source_files_properties(kernels/src/stress.cpp PROPERTIES COMPILE_OPTIONS -Wno-uninitialized)

# ulsph::io: scene files, the runner, the writers (history, VTU frames, summary.json).
add_library(ulsph_io
  io/src/scene.cpp
  io/src/plan.cpp
  io/src/scenes.cpp
  io/src/output.cpp
  io/src/runner.cpp
  io/src/describe.cpp
)
add_library(ulsph::io ALIAS ulsph_io)
set_target_properties(ulsph_io PROPERTIES EXPORT_NAME io OUTPUT_NAME ulsph_io)
ulsph_library_options(ulsph_io)
target_include_directories(ulsph_io PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/io/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ulsph_io PUBLIC ulsph::engine PRIVATE tomlplusplus::tomlplusplus ZLIB::ZLIB)

# A C API library: a shared library holding the static libraries it links inside it. Only the
# ulsph_* functions are exported; the static libraries' symbols stay hidden in it. Compiled with
# sanitizers (tools/build --sanitize), it links their runtimes itself, so that a host built
# without them (Python) can load it.
string(REGEX MATCHALL "-fsanitize=[^ ]+" ulsph_sanitizers "${CMAKE_CXX_FLAGS}")
function(ulsph_c_library target export source)
  add_library(${target} SHARED ${source})
  add_library(ulsph::${export} ALIAS ${target})
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${export} OUTPUT_NAME ${target} C_VISIBILITY_PRESET hidden
    CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
  ulsph_library_options(${target})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/capi/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_options(${target} PRIVATE LINKER:--exclude-libs,ALL)
  if(ulsph_sanitizers)
    target_link_options(${target} PRIVATE ${ulsph_sanitizers})
  endif()
endfunction()

# ulsph::c: the C API (ulsph/ulsph.h), holding the engine and io.
ulsph_c_library(ulsph_c c capi/src/ulsph_c.cpp)
target_link_libraries(ulsph_c PRIVATE ulsph::io)

# MPI (comm/: the partition over ranks and the communicator; distributed runs): AUTO builds it
# when MPI is found, ON requires it, OFF leaves it out. A build without it compiles nothing of
# comm/ and the engine, io, C API and command line are the same either way.
set(ULSPH_MPI AUTO CACHE STRING "Build the MPI part (comm/ and its tests): AUTO (when MPI is found), ON or OFF")
set_property(CACHE ULSPH_MPI PROPERTY STRINGS AUTO ON OFF)
set(ULSPH_HAVE_MPI OFF)
if(ULSPH_MPI STREQUAL "AUTO")
  find_package(MPI QUIET COMPONENTS CXX)
elseif(ULSPH_MPI)
  find_package(MPI REQUIRED COMPONENTS CXX)
endif()
if(NOT ULSPH_MPI STREQUAL "AUTO" AND NOT ULSPH_MPI)
  message(STATUS "ulsph: MPI off (ULSPH_MPI=${ULSPH_MPI}): comm/ and the MPI tests are not built")
elseif(MPI_CXX_FOUND)
  set(ULSPH_HAVE_MPI ON)
  add_library(ulsph_comm comm/src/communicator.cpp comm/src/transport.cpp comm/src/halo.cpp comm/src/partition.cpp
    comm/src/particles.cpp comm/src/distributed.cpp comm/src/runs.cpp)
  add_library(ulsph::comm ALIAS ulsph_comm)
  ulsph_library_options(ulsph_comm)
  set_target_properties(ulsph_comm PROPERTIES EXPORT_NAME comm OUTPUT_NAME ulsph_comm)
  target_include_directories(ulsph_comm PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/comm/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(ulsph_comm PUBLIC ulsph::io ulsph::engine MPI::MPI_CXX)
  # ulsph::c_mpi: the C API of the distributed engine (ulsph/ulsph_mpi.h), a shared library of its
  # own holding the engine, io and comm inside it, so that ulsph::c never needs MPI. Its MPI link
  # interface is the host's MPI target, which the package config adds (ulsphConfig.cmake.in).
  ulsph_c_library(ulsph_c_mpi c_mpi capi/src/ulsph_c_mpi.cpp)
  target_link_libraries(ulsph_c_mpi PRIVATE ulsph::comm PUBLIC $<BUILD_INTERFACE:MPI::MPI_CXX>)
  message(STATUS "ulsph: MPI ${MPI_CXX_VERSION} (${MPIEXEC_EXECUTABLE}): building comm/ and the MPI tests")
else()
  message(STATUS "ulsph: MPI not found (tools/setup installs Open MPI): comm/ and the MPI tests are not built")
endif()

if(ULSPH_BUILD_APP)
  find_package(CLI11 CONFIG REQUIRED)
  add_executable(ulsph app/main.cpp)
  target_link_libraries(ulsph PRIVATE ulsph::io CLI11::CLI11 ulsph_warnings)
  if(ULSPH_HAVE_MPI)
    # mpirun -np N ulsph run SCENE: the scene on N ranks (comm::distributed_runs).
    target_link_libraries(ulsph PRIVATE ulsph::comm)
    target_compile_definitions(ulsph PRIVATE ULSPH_WITH_MPI=1)
  endif()
  install(TARGETS ulsph RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

# --- installation and the exported package: find_package(ulsph) gives ulsph::engine, ulsph::io and ulsph::c,
# and with MPI (a package built with ULSPH_HAVE_MPI) ulsph::comm and ulsph::c_mpi ---
set(ULSPH_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/ulsph)
install(TARGETS ulsph_engine EXPORT ulsphEngineTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS ulsph_io EXPORT ulsphIoTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS ulsph_c EXPORT ulsphCTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
# radial_simd.hpp needs xsimd and is the engine's own business: not installed; ulsph_mpi.h only
# with its library.
set(ulsph_header_dirs engine/include/ulsph kernels/include/ulsph io/include/ulsph capi/include/ulsph)
set(ulsph_header_exclude PATTERN radial_simd.hpp EXCLUDE)
if(NOT ULSPH_HAVE_MPI)
  list(APPEND ulsph_header_exclude PATTERN ulsph_mpi.h EXCLUDE)
else()
  list(APPEND ulsph_header_dirs comm/include/ulsph)
  install(TARGETS ulsph_comm EXPORT ulsphCommTargets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(TARGETS ulsph_c_mpi EXPORT ulsphCMpiTargets
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
    INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT ulsphCommTargets NAMESPACE ulsph:: DESTINATION ${ULSPH_CMAKE_DIR})
  install(EXPORT ulsphCMpiTargets NAMESPACE ulsph:: DESTINATION ${ULSPH_CMAKE_DIR})
endif()
install(DIRECTORY ${ulsph_header_dirs} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} ${ulsph_header_exclude})
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/generated/ulsph/config.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/ulsph)
install(EXPORT ulsphEngineTargets NAMESPACE ulsph:: DESTINATION ${ULSPH_CMAKE_DIR})
install(EXPORT ulsphIoTargets NAMESPACE ulsph:: DESTINATION ${ULSPH_CMAKE_DIR})
install(EXPORT ulsphCTargets NAMESPACE ulsph:: DESTINATION ${ULSPH_CMAKE_DIR})
configure_package_config_file(cmake/ulsphConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/ulsphConfig.cmake
  INSTALL_DESTINATION ${ULSPH_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/ulsphConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/ulsphConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/ulsphConfigVersion.cmake
  DESTINATION ${ULSPH_CMAKE_DIR})

# Kernels measured and not used (bench/experiments): for the benchmarks and their tests.
if(ULSPH_BUILD_TESTS OR ULSPH_BUILD_BENCH)
  add_subdirectory(bench/experiments)
endif()
if(ULSPH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(ULSPH_BUILD_BENCH)
  add_subdirectory(bench)
endif()
