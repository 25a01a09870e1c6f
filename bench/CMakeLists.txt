find_package(benchmark REQUIRED)

# Google Benchmark microbenchmarks of the stages on the bending cylinder.
add_executable(bench_stages bench_stages.cpp)
target_link_libraries(bench_stages PRIVATE ulsph::io benchmark::benchmark ulsph_warnings)
target_compile_definitions(bench_stages PRIVATE ULSPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# End-to-end particle-steps/s on the cylinder, 1 and 2 threads.
add_executable(bench_throughput bench_throughput.cpp)
target_link_libraries(bench_throughput PRIVATE ulsph::io ulsph_warnings)
target_compile_definitions(bench_throughput PRIVATE ULSPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The machine's ceilings in the same run: STREAM-like triad bandwidth and the FMA peak, 1 and 2
# threads. Compiled for the engine's instruction set, so the peak is that of the kernels' ISA.
add_executable(bench_roofline bench_roofline.cpp)
target_link_libraries(bench_roofline PRIVATE benchmark::benchmark xsimd Threads::Threads ulsph_warnings)
target_compile_options(bench_roofline PRIVATE -O3 ${ULSPH_ISA_FLAGS})

# Microbenchmarks of the kernels of kernels/ from plain arrays built in the benchmark (no scene
# file), 1 and 2 threads, with bytes and flops per pair as counters.
add_executable(bench_kernels bench_kernels.cpp)
target_link_libraries(bench_kernels PRIVATE ulsph::engine ulsph_experiments benchmark::benchmark xsimd ulsph_warnings)
target_compile_options(bench_kernels PRIVATE -O3 ${ULSPH_ISA_FLAGS})
# The kernels' scalar twins (kernels/reference/), benchmarked beside the SIMD forms.
target_include_directories(bench_kernels PRIVATE ${PROJECT_SOURCE_DIR}/kernels/reference)

# The lattice-stencil kernels on a perfect 125k-particle cube, 1 and 2 threads, with bytes and flops
# per particle as counters.
add_executable(bench_stencil bench_stencil.cpp)
target_link_libraries(bench_stencil PRIVATE ulsph::engine benchmark::benchmark ulsph_warnings)
target_compile_options(bench_stencil PRIVATE -O3 ${ULSPH_ISA_FLAGS})
# The hourglass force's scalar twin (kernels/reference, test-only headers) beside its SIMD kernel.
target_include_directories(bench_stencil PRIVATE ${PROJECT_SOURCE_DIR}/kernels/reference)

# The thread pool's cost per loop (empty bodies), 1 and 2 threads.
add_executable(bench_pool bench_pool.cpp)
target_link_libraries(bench_pool PRIVATE ulsph::engine benchmark::benchmark ulsph_warnings)

# The neighbour build in ns per particle on ~130k-point lattices, 2-D and 3-D, 1 and 2 threads.
add_executable(bench_neighbours bench_neighbours.cpp)
target_link_libraries(bench_neighbours PRIVATE ulsph::engine benchmark::benchmark ulsph_warnings)

# The time-step bound's drift between reference updates against a converged estimate (JSON lines).
add_executable(time_step_drift time_step_drift.cpp)
target_link_libraries(time_step_drift PRIVATE ulsph::io ulsph_warnings)
target_compile_definitions(time_step_drift PRIVATE ULSPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Distributed TL throughput (ranks x threads), with MPI only.
if(ULSPH_HAVE_MPI)
  add_executable(mpi_throughput mpi_throughput.cpp)
  target_link_libraries(mpi_throughput PRIVATE ulsph::comm ulsph::io ulsph_warnings)
endif()
