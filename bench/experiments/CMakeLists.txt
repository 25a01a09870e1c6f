# Kernels measured and not used by the engine, kept with their numbers (docs/PERFORMANCE.md):
# the cluster-pair form of the TL F and force (cluster.hpp), which bench_kernels measures against
# the CSR kernels and test_cluster_kernels checks against the scalar references. Not installed.
add_library(ulsph_experiments STATIC cluster.cpp)
ulsph_library_options(ulsph_experiments)
target_include_directories(ulsph_experiments PUBLIC ${PROJECT_SOURCE_DIR}/bench)
target_link_libraries(ulsph_experiments PUBLIC ulsph::engine PRIVATE xsimd)
