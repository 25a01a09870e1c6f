# Hosts of the installed ulsph package (docs/embedding.md). Build them against an installation:
#   cmake --install build/release --prefix /opt/ulsph
#   cmake -S examples -B build/examples -DCMAKE_PREFIX_PATH=/opt/ulsph && cmake --build build/examples
cmake_minimum_required(VERSION 3.20)
project(ulsph_examples LANGUAGES C CXX)

find_package(ulsph 0.1 REQUIRED COMPONENTS engine c OPTIONAL_COMPONENTS c_mpi)

# The C++ host: the engine alone (Eigen and Threads are all it brings).
add_executable(cantilever cantilever.cpp)
target_link_libraries(cantilever PRIVATE ulsph::engine)

# The C host: ulsph.h and libulsph_c.so.
add_executable(cantilever_c cantilever.c)
set_target_properties(cantilever_c PROPERTIES C_STANDARD 11)
target_link_libraries(cantilever_c PRIVATE ulsph::c m)

# The C host on several ranks (ulsph_mpi.h and libulsph_c_mpi.so; a package built with MPI): run
# it with mpiexec -n 2 cantilever_mpi. It also links libulsph_c.so for its one-process check.
if(TARGET ulsph::c_mpi)
  add_executable(cantilever_mpi cantilever_mpi.c)
  set_target_properties(cantilever_mpi PROPERTIES C_STANDARD 11)
  target_link_libraries(cantilever_mpi PRIVATE ulsph::c_mpi ulsph::c m)
else()
  message(STATUS "the ulsph package has no MPI part: cantilever_mpi is not built")
endif()

# The microbenchmark host (Google Benchmark, Debian libbenchmark-dev).
find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(bench_host bench_host.cpp)
  target_link_libraries(bench_host PRIVATE ulsph::engine benchmark::benchmark)
else()
  message(STATUS "Google Benchmark not found: bench_host is not built")
endif()

# The Python host needs no build: python3 python_host.py <prefix>/lib/libulsph_c.so <prefix>/bin/ulsph SCENE OUT,
# and on 2 ranks (mpi4py): mpiexec -n 2 python3 python_host.py --mpi <prefix>/lib/libulsph_c.so
# <prefix>/lib/libulsph_c_mpi.so SCENE
