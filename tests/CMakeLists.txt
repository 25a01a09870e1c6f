find_package(doctest REQUIRED)
include(doctest)

add_library(ulsph_test_main OBJECT test_main.cpp)
target_link_libraries(ulsph_test_main PUBLIC doctest::doctest)

# The scalar, pair-by-pair reference of the corrections (tests and cross-checks only; not installed).
add_library(ulsph_reference STATIC reference/reference.cpp)
target_link_libraries(ulsph_reference PUBLIC ulsph::engine PRIVATE ulsph_warnings)
target_include_directories(ulsph_reference PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/kernels/reference)

option(ULSPH_PRECOMPILE_TEST_HEADERS "Compile the test suites with one precompiled header (OFF: each suite includes only what it names)" ON)
set(ULSPH_TESTS smoothing pair_kernels hourglass cluster_kernels stabilized_kernels correction_kernels quadratic_kernels affine_kernels stencil_kernels stencil neighbours thread_pool pipeline corrections deformation conservation determinism scene failure stabilization updated contact quadratic time_step material diagnostics probes run embedding c_api)
foreach(name IN LISTS ULSPH_TESTS)
  add_executable(test_${name} test_${name}.cpp)
  target_link_libraries(test_${name} PRIVATE ulsph::io ulsph_reference ulsph_test_main ulsph_warnings)
  target_include_directories(test_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(test_${name} PRIVATE ULSPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  doctest_discover_tests(test_${name} TEST_PREFIX "${name}: ")
  # One precompiled header for every suite (the engine, Eigen, doctest and the scene readers):
  # parsing them took about 5 s of each suite's compile under the sanitizers.
  if(ULSPH_PRECOMPILE_TEST_HEADERS)
    if(name STREQUAL "smoothing")
      target_precompile_headers(test_${name} PRIVATE support.hpp <doctest/doctest.h> <ulsph/runner.hpp> <ulsph/scenes.hpp>)
    else()
      target_precompile_headers(test_${name} REUSE_FROM test_smoothing)
    endif()
  endif()
endforeach()
# The cluster kernels are an experiment of bench/experiments, outside the engine.
target_link_libraries(test_cluster_kernels PRIVATE ulsph_experiments)
# The pair kernels' other SIMD forms: the same tests compiled with the kernels for AVX2 + FMA
# (x86-64-v3, when this machine runs it) and without either (x86-64-v2, the portable loops).
include(CheckCXXSourceRuns)
check_cxx_source_runs("int main() { return __builtin_cpu_supports(\"avx2\") && __builtin_cpu_supports(\"fma\") ? 0 : 1; }"
                      ULSPH_HOST_RUNS_X86_64_V3)
set(ulsph_kernel_isas x86-64-v2)
if(ULSPH_HOST_RUNS_X86_64_V3)
  list(APPEND ulsph_kernel_isas x86-64-v3)
endif()
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  foreach(isa IN LISTS ulsph_kernel_isas)
    string(REPLACE "-" "_" tag ${isa})
    add_executable(test_pair_kernels_${tag} test_pair_kernels.cpp test_stabilized_kernels.cpp test_cluster_kernels.cpp
      test_stencil_kernels.cpp
      ${PROJECT_SOURCE_DIR}/kernels/src/total_lagrangian.cpp ${PROJECT_SOURCE_DIR}/kernels/src/stabilized.cpp
      ${PROJECT_SOURCE_DIR}/bench/experiments/cluster.cpp ${PROJECT_SOURCE_DIR}/kernels/src/stencil.cpp
      ${PROJECT_SOURCE_DIR}/kernels/src/stabilized_stencil.cpp
      ${PROJECT_SOURCE_DIR}/kernels/src/correction.cpp ${PROJECT_SOURCE_DIR}/kernels/src/stress.cpp)
    target_include_directories(test_pair_kernels_${tag} PRIVATE ${PROJECT_SOURCE_DIR}/kernels/include
      ${PROJECT_SOURCE_DIR}/kernels/reference ${PROJECT_SOURCE_DIR}/bench)
    target_link_libraries(test_pair_kernels_${tag} PRIVATE Eigen3::Eigen xsimd ulsph_test_main ulsph_warnings)
    target_compile_options(test_pair_kernels_${tag} PRIVATE -march=${isa})
    target_compile_features(test_pair_kernels_${tag} PRIVATE cxx_std_20)
    doctest_discover_tests(test_pair_kernels_${tag} TEST_PREFIX "pair_kernels ${isa}: ")
  endforeach()
endif()

# The C API through libulsph_c.so, as C hosts link it (the engine inside it is its own copy).
target_link_libraries(test_c_api PRIVATE ulsph::c)
# Out of memory is status 4, under a virtual-memory limit as the CLI's exit 5 is (and not under
# AddressSanitizer, which reserves terabytes of address space).
add_executable(c_api_oom c_api_oom.cpp)
target_link_libraries(c_api_oom PRIVATE ulsph::c ulsph_warnings)
add_test(NAME "c_api: out of memory is status 4 with a message"
  COMMAND /bin/sh -c "ulimit -v 400000 && exec $<TARGET_FILE:c_api_oom> ${PROJECT_SOURCE_DIR}/scenes/bending_cylinder.toml")
set_tests_properties("c_api: out of memory is status 4 with a message" PROPERTIES LABELS no_sanitize)

# An unknown instruction set is refused at configure time, naming the accepted values (it fails
# before any package is looked for: a second or so).
add_test(NAME "cmake: an unknown ULSPH_ISA is refused with the accepted values"
  COMMAND ${CMAKE_COMMAND} -DPROGRAM=${CMAKE_COMMAND} -DEXPECT_CODE=1
    # CMake wraps the message: any run of spaces and newlines between the words.
    "-DEXPECT_TEXT=ULSPH_ISA[\n ]+is[\n ]+'x86-64-v9':[\n ]+expected[\n ]+one[\n ]+of[\n ]+native,[\n ]+x86-64-v2,[\n ]+x86-64-v3,[\n ]+x86-64-v4,[\n ]+generic"
    "-DARGS=-S|${PROJECT_SOURCE_DIR}|-B|${CMAKE_CURRENT_BINARY_DIR}/isa_refused|-DULSPH_ISA=x86-64-v9"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)

# The command-line program's errors and exit codes (docs/running.md, "Exit codes"):
# ulsph_cli_test(NAME CODE REGEX ARG...) runs `ulsph ARG...` and expects the exit code and text.
set(cylinder ${PROJECT_SOURCE_DIR}/scenes/bending_cylinder.toml)
function(ulsph_cli_test name code regex)
  string(REPLACE ";" "|" args "${ARGN}")
  add_test(NAME "cli: ${name}"
    COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:ulsph> -DEXPECT_CODE=${code} "-DEXPECT_TEXT=${regex}"
      "-DARGS=${args}" -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
endfunction()
if(TARGET ulsph)
  set(out ${CMAKE_CURRENT_BINARY_DIR})
  ulsph_cli_test("missing scene file is a clear error" 2
    "no_such.toml: cannot read the scene file \\(no such file\\)" run no_such.toml)
  ulsph_cli_test("bad --set value names the key" 2
    "key 'material.density' \\(from --set\\): expected a positive number, got the string"
    run ${cylinder} --set material.density=heavy)
  ulsph_cli_test("unstable run exits 3 naming particle, step, time and the time step as the cause" 3
    "run failed: step [0-9]+, t = [0-9.e-]+ s: particle [0-9]+ at.*likely cause: the fixed time step discretization.dt = 0.004 s"
    run ${cylinder} --set discretization.spacing=0.08 --set discretization.dt=0.004 --set output.frames=false
    --out ${out}/cli_unstable)
  ulsph_cli_test("a short cylinder run completes" 0 "completed: [0-9]+ particles.*bytes per particle-frame"
    run ${cylinder} --set discretization.spacing=0.08 --set scene.end_time=0.05 --threads 2 --out ${out}/cli_short)
  # Command-line parse errors are bad arguments (2); help and version are not errors.
  ulsph_cli_test("no scene is a bad argument" 2 "scene is required" run)
  ulsph_cli_test("an unknown option is a bad argument" 2 "--bogus" run ${cylinder} --bogus)
  ulsph_cli_test("an unknown subcommand is a bad argument" 2 "A subcommand is required" bogus)
  ulsph_cli_test("--threads 0 is a bad argument" 2 "--threads" run ${cylinder} --threads 0)
  # Started by an MPI launcher as several processes (Open MPI's and MPICH's variables), a build
  # without MPI refuses instead of running N copies into one folder (with MPI: tests/mpi).
  if(NOT ULSPH_HAVE_MPI)
  foreach(launcher "OMPI_COMM_WORLD_SIZE=2;OMPI_COMM_WORLD_RANK=0" "PMI_SIZE=3;PMI_RANK=0")
    string(REGEX MATCH "^[A-Z_]+" var "${launcher}")
    set(test "cli: started as several MPI processes (${var}), a run is refused before it writes anything")
    add_test(NAME "${test}"
      COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:ulsph> -DEXPECT_CODE=2
        "-DEXPECT_TEXT=started as [23] processes by an MPI launcher.*Run it without mpirun"
        "-DARGS=run|${cylinder}|--out|${out}/cli_launcher_${var}" -DEXPECT_ABSENT=${out}/cli_launcher_${var} -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
    set_tests_properties("${test}" PROPERTIES ENVIRONMENT "${launcher}")
  endforeach()
  endif()
  ulsph_cli_test("a fractional --threads is a bad argument" 2 "--threads" run ${cylinder} --threads 1.5)
  ulsph_cli_test("an unreadable --max-memory is a bad argument" 2 "--max-memory" run ${cylinder} --max-memory lots)
  ulsph_cli_test("--help exits 0" 0 "run a scene file" --help)
  ulsph_cli_test("--version exits 0 and names the instruction set" 0
    "[0-9]+[.][0-9]+[.][0-9]+ \\(instruction set (native|x86-64-v[234]|generic)" --version)
  # Refusals before the run starts name the key or flag to change.
  ulsph_cli_test("a run too large for the memory is refused with the estimate" 2
    "key 'discretization.spacing': the run needs about [0-9.]+ TB \\(1.04e[+]09 particles.*80% of the available.*--max-memory"
    run ${cylinder} --set discretization.spacing=0.001)
  ulsph_cli_test("--max-memory lowers the limit" 2 "above the limit of 1.05 MB \\(set by --max-memory\\)"
    run ${cylinder} --max-memory 1MB)
  ulsph_cli_test("a run of thousands of hours is refused" 2
    "key 'discretization.cfl': the run needs 2.32e[+]09 steps.*hours.*--max-hours" run ${cylinder} --set discretization.cfl=1e-6)
  ulsph_cli_test("a fractional integer key is an error" 2
    "key 'cylinder.fixed_layers' \\(from --set\\): expected an integer" run ${cylinder} --set cylinder.fixed_layers=1.5)
  ulsph_cli_test("too few neighbours is an error naming h_over_dx" 2
    "key 'discretization.h_over_dx': 0.7 gives 6 neighbours per interior particle" run ${cylinder} --set discretization.h_over_dx=0.7)
  ulsph_cli_test("too many neighbours is an error naming h_over_dx" 2
    "key 'discretization.h_over_dx': 1e[+]06 gives" run ${cylinder} --set discretization.h_over_dx=1e6)
  ulsph_cli_test("every particle fixed is an error" 2 "key 'cylinder.fixed_layers': .*every particle would be fixed"
    run ${cylinder} --set cylinder.fixed_layers=81)
  ulsph_cli_test("a punch wider than its block is an error" 2 "key 'punch.half_width'"
    run ${PROJECT_SOURCE_DIR}/scenes/punch.toml --set punch.half_width=0.04)
  ulsph_cli_test("a clamp longer than the plate is an error" 2 "key 'plate.clamp_length'"
    run ${PROJECT_SOURCE_DIR}/scenes/oscillating_plate.toml --set plate.clamp_length=0.3)
  ulsph_cli_test("a twisting column too coarse for its section is an error" 2
    "key 'discretization.spacing': 0.5.* m is too coarse for a column of side 1"
    run ${PROJECT_SOURCE_DIR}/scenes/twisting_column.toml --set discretization.spacing=0.5)
  ulsph_cli_test("a twisting column with every layer fixed is an error" 2
    "key 'column.fixed_layers': 60 fixed layers, but the column has only 60.*every particle would be fixed"
    run ${PROJECT_SOURCE_DIR}/scenes/twisting_column.toml --set column.fixed_layers=60)
  ulsph_cli_test("an output folder that cannot be created exits 4" 4 "output error: cannot create the output folder"
    run ${cylinder} --set discretization.spacing=0.08 --out /dev/null/ulsph)
  # A completed but distorted run says so.
  ulsph_cli_test("a distorted run warns on the terminal" 0 "completed.*warning: mode_indicator_max reached"
    run ${cylinder} --set discretization.spacing=0.08 --set cylinder.velocity=18.8 --set scene.end_time=0.05
    --set output.frames=false --out ${out}/cli_distorted)
  # Out of memory has its own code. Not under AddressSanitizer, which reserves terabytes of
  # address space and aborts instead of throwing.
  add_test(NAME "cli: out of memory exits 5"
    COMMAND ${CMAKE_COMMAND} -DPROGRAM=/bin/sh -DEXPECT_CODE=5 "-DEXPECT_TEXT=out of memory"
      "-DARGS=-c|ulimit -v 400000 && exec $<TARGET_FILE:ulsph> run ${cylinder} --set discretization.spacing=0.011 --set scene.end_time=0.001 --max-memory 100GB --out ${out}/cli_oom"
      -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
  set_tests_properties("cli: out of memory exits 5" PROPERTIES LABELS no_sanitize)
  # A full disk, as a file-size limit of 16 blocks (8 or 16 kB as the shell counts them; the coarse
  # cylinder's first frame is 31 kB, its summary and history under 3 kB): exit 4, with the file and
  # the system's reason (test_run checks the folder it leaves).
  add_test(NAME "cli: a run whose disk fills up exits 4 naming the file and the reason"
    COMMAND ${CMAKE_COMMAND} -DPROGRAM=/bin/sh -DEXPECT_CODE=4
      "-DEXPECT_TEXT=output error: error while writing [^ ]*cli_full_disk/frames/bending_cylinder_00000.vtu.tmp \\(File too large\\)"
      "-DARGS=-c|trap '' XFSZ && ulimit -f 16 && exec $<TARGET_FILE:ulsph> run ${cylinder} --set discretization.spacing=0.08 --set scene.end_time=0.01 --out ${out}/cli_full_disk"
      -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
endif()

# Scene-parser fuzzing: a seeded random-mutation driver in every build (so also under the
# sanitizer build), and libFuzzer with ASan and UBSan when clang has it.
add_executable(fuzz_scene_driver fuzz_driver.cpp fuzz_scene.cpp)
target_link_libraries(fuzz_scene_driver PRIVATE ulsph::io ulsph_warnings)
target_compile_definitions(fuzz_scene_driver PRIVATE ULSPH_FUZZ_WITH_ENGINE)
add_test(NAME "fuzz: 20000 seeded mutations of the shipped scenes load, plan and build without a crash"
  COMMAND fuzz_scene_driver ${PROJECT_SOURCE_DIR}/scenes 20000 1)
set(ULSPH_FUZZ_CLANG /usr/bin/clang++ CACHE FILEPATH "clang++ with libFuzzer for the scene fuzz target (empty: none)")
set(ULSPH_FUZZ_SECONDS 20 CACHE STRING "seconds the libFuzzer test runs")
set(have_libfuzzer OFF)
if(ULSPH_FUZZ_CLANG AND EXISTS ${ULSPH_FUZZ_CLANG})
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/libfuzzer_probe.cpp
    "extern \"C\" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }\n")
  execute_process(COMMAND ${ULSPH_FUZZ_CLANG} -fsanitize=fuzzer ${CMAKE_CURRENT_BINARY_DIR}/libfuzzer_probe.cpp
      -o ${CMAKE_CURRENT_BINARY_DIR}/libfuzzer_probe RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
  if(rc EQUAL 0)
    set(have_libfuzzer ON)
  endif()
endif()
if(have_libfuzzer)
  get_target_property(eigen_include Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
  set(fuzz_sources ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_scene.cpp ${PROJECT_SOURCE_DIR}/io/src/scene.cpp
    ${PROJECT_SOURCE_DIR}/engine/src/settings.cpp ${PROJECT_SOURCE_DIR}/io/src/plan.cpp)
  file(GLOB fuzz_headers ${PROJECT_SOURCE_DIR}/engine/include/ulsph/*.hpp ${PROJECT_SOURCE_DIR}/io/include/ulsph/*.hpp
    ${PROJECT_SOURCE_DIR}/kernels/include/ulsph/kernels/*.hpp)
  set(fuzz_binary ${CMAKE_CURRENT_BINARY_DIR}/fuzz_scene_libfuzzer)
  add_custom_command(OUTPUT ${fuzz_binary}
    COMMAND ${ULSPH_FUZZ_CLANG} -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
      -DTOML_HEADER_ONLY=0 -DTOML_SHARED_LIB=1 -I${PROJECT_SOURCE_DIR}/engine/include
      -I${PROJECT_SOURCE_DIR}/io/include -I${PROJECT_SOURCE_DIR}/kernels/include -I${eigen_include} ${fuzz_sources} -ltomlplusplus -o ${fuzz_binary}
    DEPENDS ${fuzz_sources} ${fuzz_headers}
    COMMENT "Building the libFuzzer scene target with ${ULSPH_FUZZ_CLANG}")
  add_custom_target(fuzz_scene_libfuzzer ALL DEPENDS ${fuzz_binary})
  add_test(NAME "fuzz: libFuzzer with ASan and UBSan on the scene loader finds no crash"
    COMMAND ${CMAKE_COMMAND} -DFUZZER=${fuzz_binary} -DSEEDS=${PROJECT_SOURCE_DIR}/scenes
      -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/fuzz_corpus -DSECONDS=${ULSPH_FUZZ_SECONDS}
      -P ${CMAKE_CURRENT_SOURCE_DIR}/run_libfuzzer.cmake)
  # The fuzzer is its own ASan/UBSan build: the sanitizer suite need not run it again.
  set_tests_properties("fuzz: libFuzzer with ASan and UBSan on the scene loader finds no crash" PROPERTIES
    LABELS fuzz TIMEOUT 300)
else()
  message(STATUS "clang++ with libFuzzer not found: the seeded mutation driver is the only scene fuzzer")
endif()

# TEST_CASE names must survive doctest_discover_tests (no ';').
add_test(NAME "suite: every TEST_CASE name reaches ctest"
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_test_names.cmake)

# The installed package as users get it: one install and one configure of tests/installed, which
# builds examples/ and the snippets of docs/embedding.md, docs/mpi.md and README.md against find_package(ulsph)
# (a Debug project against the Release engine); then each host runs.
set(installed ${CMAKE_CURRENT_BINARY_DIR}/installed)
set(python_preload "")
# The C++ blocks of the documentation compile in one translation unit here and each in its own in
# the sanitizer build (tests/installed/CMakeLists.txt says why): CI checks both.
set(sanitized OFF)
if(CMAKE_CXX_FLAGS MATCHES "-fsanitize=[a-z,]*address")
  # Python is not built with ASan: loading the instrumented libulsph_c.so needs its runtime first.
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libasan.so OUTPUT_VARIABLE python_preload
    OUTPUT_STRIP_TRAILING_WHITESPACE)
  set(sanitized ON)
endif()
add_test(NAME "examples: install the package, build the examples and the documentation's snippets against it"
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/installed
    -DWORK_DIR=${installed} -DCONFIG=$<CONFIG> -DEXAMPLES_DIR=${PROJECT_SOURCE_DIR}/examples
    "-DDOCS=${PROJECT_SOURCE_DIR}/docs/embedding.md|${PROJECT_SOURCE_DIR}/docs/mpi.md|${PROJECT_SOURCE_DIR}/README.md"
    "-DSNIPPET_ARGS=${PROJECT_SOURCE_DIR}/scenes/oscillating_plate.toml"
    "-DCXX_FLAGS=${CMAKE_CXX_FLAGS}" "-DLINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS}" "-DPYTHON_PRELOAD=${python_preload}" -DSTANDALONE=${sanitized}
    -P ${CMAKE_CURRENT_SOURCE_DIR}/installed/run.cmake)
set_tests_properties("examples: install the package, build the examples and the documentation's snippets against it"
  PROPERTIES FIXTURES_SETUP installed TIMEOUT 900)
set(examples_bin ${installed}/build/examples)
# The cantilevers settle for 2.5 periods (60k steps): 3 s here, a minute each under the sanitizers,
# which run them for a twentieth of a period instead (the tip must move down). The beam-theory
# check is this build's; the sanitizer build checks the same calls for memory errors.
set(cantilever_args 6 8)
set(cantilever_check "converges to beam theory")
if(sanitized)
  set(cantilever_args --quick)
  set(cantilever_check "bends under its weight (beam theory: the release suite)")
endif()
set(cpp_cantilever "examples: a C++ host's cantilever from its own arrays ${cantilever_check}")
set(c_cantilever "examples: a C host's cantilever through ulsph.h ${cantilever_check}")
add_test(NAME ${cpp_cantilever} COMMAND ${examples_bin}/cantilever ${cantilever_args})
add_test(NAME ${c_cantilever} COMMAND ${examples_bin}/cantilever_c ${cantilever_args})
add_test(NAME "examples: a Python ctypes host from arrays matches the command line's run of the same scene"
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/examples/python_host.py ${installed}/prefix/lib/libulsph_c.so
    ${installed}/prefix/bin/ulsph ${PROJECT_SOURCE_DIR}/scenes/bending_cylinder.toml ${installed}/python_host
    discretization.spacing=0.08 scene.end_time=0.05 output.frames=false)
add_test(NAME "docs: every C, C++ and Python block of README.md, docs/embedding.md and docs/mpi.md compiles and runs"
  COMMAND ${CMAKE_CTEST_COMMAND} --test-dir ${installed}/build -L snippet --output-on-failure)
set(installed_tests ${cpp_cantilever} ${c_cantilever}
  "examples: a Python ctypes host from arrays matches the command line's run of the same scene"
  "docs: every C, C++ and Python block of README.md, docs/embedding.md and docs/mpi.md compiles and runs")
find_package(benchmark QUIET)
if(benchmark_FOUND)
  # The numbers of a Debug host against the Release engine are in docs/embedding.md; here it only
  # has to run and check the force it timed.
  add_test(NAME "examples: the microbenchmark host times the internal force through the public API"
    COMMAND ${examples_bin}/bench_host --side 12 --benchmark_min_time=0.01)
  list(APPEND installed_tests "examples: the microbenchmark host times the internal force through the public API")
endif()
set_tests_properties(${installed_tests} PROPERTIES FIXTURES_REQUIRED installed)
if(python_preload)
  set_tests_properties("examples: a Python ctypes host from arrays matches the command line's run of the same scene"
    PROPERTIES ENVIRONMENT "LD_PRELOAD=${python_preload};ASAN_OPTIONS=detect_leaks=0")
endif()

# VTU frames decode and agree with history.csv, and VTK's own reader opens them (Debian's
# python3 with numpy and python3-vtk9, from tools/setup).
if(TARGET ulsph AND EXISTS /usr/bin/python3)
  add_test(NAME "frames: VTU frames decode and agree with history.csv"
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_frames.py ${CMAKE_CURRENT_BINARY_DIR}/cli_short)
  add_test(NAME "frames: VTK's XML reader opens every frame and reads the same arrays"
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_frames_vtk.py ${CMAKE_CURRENT_BINARY_DIR}/cli_short)
  set_tests_properties("frames: VTU frames decode and agree with history.csv"
    "frames: VTK's XML reader opens every frame and reads the same arrays" PROPERTIES FIXTURES_REQUIRED short_run)
  set_tests_properties("cli: a short cylinder run completes" PROPERTIES FIXTURES_SETUP short_run)
  add_test(NAME "cli: SIGINT and SIGTERM end a run cleanly with status interrupted"
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_interrupt.py $<TARGET_FILE:ulsph> ${cylinder}
      ${CMAKE_CURRENT_BINARY_DIR}/cli_interrupt)
  # Resident memory under AddressSanitizer is not the engine's.
  add_test(NAME "run: the memory estimate bounds the measured peak"
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_memory_estimate.py $<TARGET_FILE:ulsph>
      ${PROJECT_SOURCE_DIR}/scenes ${CMAKE_CURRENT_BINARY_DIR}/memory_estimate)
  set_tests_properties("run: the memory estimate bounds the measured peak" PROPERTIES LABELS no_sanitize)
  # The stability report's quick suite (16 short runs, a few seconds here): too slow and no
  # different under the sanitizers, whose build runs the same scenes in the tests above.
  add_test(NAME "tools: stability --quick reports every run, with a message for each that did not complete"
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_stability_quick.py ${PROJECT_SOURCE_DIR}/tools
      $<TARGET_FILE:ulsph> ${CMAKE_CURRENT_BINARY_DIR}/stability_quick)
  set_tests_properties("tools: stability --quick reports every run, with a message for each that did not complete"
    PROPERTIES LABELS no_sanitize)
  # tools/study's quick grid (4 short plate runs, seconds) through this build's ulsph; like the
  # stability suite, not rerun under the sanitizers.
  add_test(NAME "tools: study plate --quick writes a CSV with every run's status and finite errors, and the figure"
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_study.py ${PROJECT_SOURCE_DIR}/tools
      $<TARGET_FILE:ulsph> ${CMAKE_CURRENT_BINARY_DIR}/study_quick)
  set_tests_properties("tools: study plate --quick writes a CSV with every run's status and finite errors, and the figure"
    PROPERTIES LABELS no_sanitize)
  # Every shipped scene completes with the formulation it ships (issue 27): each file of scenes/ run
  # as it is, but at twice its spacing (seconds each; a new file gets its test at the next cmake).
  # Not rerun under the sanitizers: the same code runs in the short scene runs above.
  file(GLOB shipped_scenes CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/scenes/*.toml)
  foreach(scene_file IN LISTS shipped_scenes)
    get_filename_component(scene_name ${scene_file} NAME)
    set(scene_test "scenes: ${scene_name} as shipped completes its end time (exit 0, status completed, J > 0) at twice its spacing")
    add_test(NAME ${scene_test}
      COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_scene_completes.py $<TARGET_FILE:ulsph> ${scene_file}
        ${CMAKE_CURRENT_BINARY_DIR}/shipped_scenes/${scene_name})
    set_tests_properties(${scene_test} PROPERTIES TIMEOUT 120 LABELS no_sanitize)
  endforeach()
endif()

# The engine's corrections match numpy on the 12 x 12 grid: tools/sph_weights.py always, and the
# script the method was first specified with as an optional extra when a checkout of it sits beside
# the repository.
add_executable(dump_weights_2d dump_weights_2d.cpp)
target_link_libraries(dump_weights_2d PRIVATE ulsph_reference ulsph_warnings)
set(ULSPH_SHARED_REFERENCE ${PROJECT_SOURCE_DIR}/../shared/reference/stabilization_2d.py)
if(EXISTS /usr/bin/python3 AND EXISTS ${ULSPH_SHARED_REFERENCE})
  add_test(NAME "reference: C++ weights match stabilization_2d.py on its 12 x 12 grid"
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_reference_2d.py $<TARGET_FILE:dump_weights_2d>
      ${ULSPH_SHARED_REFERENCE})
else()
  message(STATUS "${ULSPH_SHARED_REFERENCE} not found: the optional numpy cross-check is not registered")
endif()
add_test(NAME "reference: C++ weights match tools/sph_weights.py on the 12 x 12 grid"
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_reference_2d.py $<TARGET_FILE:dump_weights_2d>
    ${PROJECT_SOURCE_DIR}/tools)
add_test(NAME "reference: C++ quadratic-form weights match tools/sph_weights.py on the 12 x 12 grid"
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_quadratic_2d.py $<TARGET_FILE:dump_weights_2d>
    ${PROJECT_SOURCE_DIR}/tools)
# The punch's force error per depth band (tools/results punch) is runlib.band_mean's.
add_test(NAME "tools: runlib.band_mean averages a history over a band and gives none for a band it does not cover"
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_runlib.py ${PROJECT_SOURCE_DIR}/tools)
add_test(NAME "tools: sph_weights.py holds its own identities (and reproduces stabilization_2d.py when it is checked out beside the repository)"
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/sph_weights.py --selftest)
# The stress-point variant of tools/linear_stability (under a minute; pure numpy, so not rerun
# under the sanitizers): linear fields give the exact F at every stress point, the wave speeds
# converge to the continuum's, the stiffness is block-circulant and two nonlinear runs of the
# full scheme grow at the rate of its Floquet model.
add_test(NAME "tools: linear_stability's stress-point model holds its checks (linear fields, wave speeds, Floquet against nonlinear runs)"
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/linear_stability --selftest-stress-points --quick)
set_tests_properties("tools: linear_stability's stress-point model holds its checks (linear fields, wave speeds, Floquet against nonlinear runs)"
  PROPERTIES LABELS no_sanitize)
# The pair penalty and the Updated Reference Lagrangian model of tools/linear_stability (issue 27;
# pure numpy, seconds): zero on affine motion, conservation, and nonlinear runs of each scheme at the
# rate of its Floquet model.
add_test(NAME "tools: linear_stability's pair penalty holds its checks (zero on affine motion, conservation, Floquet against nonlinear runs)"
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/linear_stability --selftest-hourglass --quick)
add_test(NAME "tools: linear_stability's updated reference Lagrangian model holds its checks (upwind dissipation, pair force, Floquet against nonlinear runs)"
  COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/linear_stability --selftest-url --quick)
set_tests_properties("tools: linear_stability's pair penalty holds its checks (zero on affine motion, conservation, Floquet against nonlinear runs)"
  "tools: linear_stability's updated reference Lagrangian model holds its checks (upwind dissipation, pair force, Floquet against nonlinear runs)"
  PROPERTIES LABELS no_sanitize)
# The documentation stays inside the repository: the rule is in check_doc_paths.py.
add_test(NAME "docs: no Markdown file links to or names a path outside the repository, and every relative link resolves"
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_doc_paths.py ${PROJECT_SOURCE_DIR})

# ARCHITECTURE.md's stage tables are generated from the pipelines the engine builds (`ulsph
# describe`): they fail here when the code changes and the document does not (tools/architecture
# rewrites them).
if(TARGET ulsph)
  add_test(NAME "docs: ARCHITECTURE.md's stage tables are those ulsph describe gives for the shipped scenes"
    COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tools/architecture --check --ulsph $<TARGET_FILE:ulsph>)
  # The describe command itself: every formulation's phases, a stage with its reads and writes.
  ulsph_cli_test("describe prints each formulation's stages with their reads and writes" 0
    "stabilized updated Lagrangian, hessian = quadratic, reference = current.*evaluate:.*quadratic_stabilized_internal_force: reads [a-z_, ]*quadratic_gradient_weight[a-z_, ]*. writes force"
    describe ${cylinder} --all)
  ulsph_cli_test("describe of a bad scene key is exit 2 naming the key" 2 "formulation.kind"
    describe ${cylinder} --set formulation.kind=nonsense)
endif()

# The committed CalculiX reference of the plate (tools/fe_reference; the test reads only
# docs/fe/oscillating_plate and the scene file, CalculiX is not needed).
add_test(NAME "fe: the committed CalculiX plate period is within 1% of the analytic one from the scene's keys"
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_fe_plate.py ${PROJECT_SOURCE_DIR})
# The FE punch is frictionless (issue 27): its rigid strip has nodes of its own, none of the block's
# (the deck alone, no CalculiX); and, where ccx is installed, a short static run slides the block's
# top nodes outward under the punch (skipped, saying so, without ccx).
add_test(NAME "fe: the punch deck gives the rigid strip its own nodes, none of the block's in its node set or master surface"
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_fe_punch.py ${PROJECT_SOURCE_DIR} deck
    ${CMAKE_CURRENT_BINARY_DIR}/fe_punch_deck)
add_test(NAME "fe: under the frictionless punch the block's top nodes slide outward (ccx, a short static deck)"
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_fe_punch.py ${PROJECT_SOURCE_DIR} slide
    ${CMAKE_CURRENT_BINARY_DIR}/fe_punch_slide)
set_tests_properties("fe: under the frictionless punch the block's top nodes slide outward (ccx, a short static deck)"
  PROPERTIES TIMEOUT 300 SKIP_REGULAR_EXPRESSION "ccx not found: skipping the sliding check" LABELS no_sanitize)

# MPI (comm/): the partition's unit tests, and the self test run under the MPI launcher on 1, 2,
# 3, 4 and 8 ranks (more than 2 oversubscribe this 2-core machine). Every launcher test has a timeout. Open MPI
# refuses root without --allow-run-as-root and more ranks than cores without --oversubscribe:
# CI runs as root on 2 cores, so both are allowed (tools/mpirun does the same for users).
if(ULSPH_HAVE_MPI)
  add_executable(test_partition mpi/test_partition.cpp)
  target_link_libraries(test_partition PRIVATE ulsph::comm ulsph_test_main ulsph_warnings)
  doctest_discover_tests(test_partition TEST_PREFIX "partition: ")
  add_executable(mpi_selftest mpi/mpi_selftest.cpp)
  target_link_libraries(mpi_selftest PRIVATE ulsph::comm ulsph_warnings)
  # Open MPI's own switches as environment (other MPIs ignore them): root, and more ranks than cores.
  # Unbound: Open MPI binds each of at most 2 ranks to one core, where a rank's threads would share it.
  set(ulsph_mpi_env OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
      OMPI_MCA_hwloc_base_binding_policy=none)
  foreach(ranks 1 2 3 4 8)
    add_test(NAME "mpi: the partition, the ordered reductions and a raised flag agree on ${ranks} ranks"
      COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${ranks} ${MPIEXEC_PREFLAGS}
              $<TARGET_FILE:mpi_selftest> ${MPIEXEC_POSTFLAGS})
    set_tests_properties("mpi: the partition, the ordered reductions and a raised flag agree on ${ranks} ranks"
      PROPERTIES TIMEOUT 60 LABELS mpi ENVIRONMENT "${ulsph_mpi_env}"
                 PASS_REGULAR_EXPRESSION "mpi_selftest: ${ranks} ranks, 0 failures")
  endforeach()
  # A scene's body on several ranks gives the one-process bits (TL: the cylinder in 3-D, the
  # plate in 2-D), at 1 and 2 threads per rank; and an unstable run stops every rank alike.
  add_executable(mpi_distributed mpi/mpi_distributed.cpp)
  target_link_libraries(mpi_distributed PRIVATE ulsph::comm ulsph::io ulsph_warnings)
  function(ulsph_mpi_test name ranks)
    add_test(NAME "mpi: ${name}"
      COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${ranks} ${MPIEXEC_PREFLAGS} ${ARGN} ${MPIEXEC_POSTFLAGS})
    set_tests_properties("mpi: ${name}" PROPERTIES TIMEOUT 120 LABELS mpi ENVIRONMENT "${ulsph_mpi_env}"
      PASS_REGULAR_EXPRESSION "mpi_distributed: ${ranks} ranks, 0 failures")
  endfunction()
  set(cyl ${PROJECT_SOURCE_DIR}/scenes/bending_cylinder.toml)
  set(plate ${PROJECT_SOURCE_DIR}/scenes/oscillating_plate.toml)
  foreach(rt "2 1" "3 1" "2 2")
    string(REPLACE " " ";" rt "${rt}")
    list(GET rt 0 ranks)
    list(GET rt 1 threads)
    ulsph_mpi_test("TL cylinder on ${ranks} ranks x ${threads} threads is bitwise one process" ${ranks}
      $<TARGET_FILE:mpi_distributed> ${cyl} 40 ${threads} discretization.spacing=0.08)
    ulsph_mpi_test("TL plate on ${ranks} ranks x ${threads} threads is bitwise one process" ${ranks}
      $<TARGET_FILE:mpi_distributed> ${plate} 40 ${threads} discretization.spacing=0.002)
  endforeach()
  # Compact parts on more ranks than cores (oversubscribed): 4 and 8 boxes of the bisection, each
  # with ghosts on several faces.
  foreach(ranks 4 8)
    ulsph_mpi_test("TL cylinder on ${ranks} ranks is bitwise one process" ${ranks}
      $<TARGET_FILE:mpi_distributed> ${cyl} 40 1 discretization.spacing=0.08)
    ulsph_mpi_test("stabilized cylinder on ${ranks} ranks is bitwise one process" ${ranks}
      $<TARGET_FILE:mpi_distributed> ${cyl} 20 1 discretization.spacing=0.08 formulation.kind=stabilized formulation.update_every=4)
  endforeach()
  # Rigid contact: the punch (symmetry walls and the moving tool) and the rings (a wall).
  set(punch ${PROJECT_SOURCE_DIR}/scenes/punch.toml)
  set(rings ${PROJECT_SOURCE_DIR}/scenes/rubber_rings.toml)
  ulsph_mpi_test("TL punch with rigid contact on 3 ranks is bitwise one process" 3
    $<TARGET_FILE:mpi_distributed> ${punch} 300 1 formulation.kind=total discretization.spacing=0.0005)
  ulsph_mpi_test("TL rings with wall contact on 2 ranks x 2 threads is bitwise one process" 2
    $<TARGET_FILE:mpi_distributed> ${rings} 300 2 formulation.kind=total discretization.spacing=0.002)
  ulsph_mpi_test("each of 3 ranks passing its own particles in its own order gets one process's bits (punch)" 3
    $<TARGET_FILE:mpi_distributed> --parts ${punch} 200 1 formulation.kind=total discretization.spacing=0.0005)
  ulsph_mpi_test("each of 2 ranks passing its own particles in its own order gets one process's bits (cylinder)" 2
    $<TARGET_FILE:mpi_distributed> --parts ${cyl} 40 1 discretization.spacing=0.08)
  ulsph_mpi_test("an unstable TL run on 2 ranks stops every rank with the one-process message" 2
    $<TARGET_FILE:mpi_distributed> --fail ${cyl} 1 discretization.spacing=0.08 discretization.dt=0.004)
  # The updated Lagrangian family: every reference update re-partitions the ranks (neighbours of
  # the new reference, new ghosts, the exchanges of f0, P and the force records when stabilized).
  ulsph_mpi_test("UL cylinder on 3 ranks re-partitions at every update and is bitwise one process" 3
    $<TARGET_FILE:mpi_distributed> ${cyl} 30 1 discretization.spacing=0.08 formulation.kind=updated formulation.update_every=5)
  ulsph_mpi_test("stabilized cylinder on 2 ranks x 2 threads is bitwise one process" 2
    $<TARGET_FILE:mpi_distributed> ${cyl} 30 2 discretization.spacing=0.08 formulation.kind=stabilized formulation.update_every=4)
  ulsph_mpi_test("stabilized cylinder without updates (the lattice stencil) on 2 ranks x 2 threads is bitwise one process" 2
    $<TARGET_FILE:mpi_distributed> ${cyl} 30 2 discretization.spacing=0.08 formulation.kind=stabilized formulation.update_every=0)
  ulsph_mpi_test("stabilized plate without updates (the lattice stencil) on 3 ranks is bitwise one process" 3
    $<TARGET_FILE:mpi_distributed> ${plate} 30 1 discretization.spacing=0.002 formulation.kind=stabilized formulation.update_every=0)
  ulsph_mpi_test("stabilized plate updated every step on 3 ranks is bitwise one process" 3
    $<TARGET_FILE:mpi_distributed> ${plate} 30 1 discretization.spacing=0.002 formulation.kind=stabilized formulation.update_every=1)
  ulsph_mpi_test("TL punch with the hourglass force (the lattice stencil) on 3 ranks is bitwise one process" 3
    $<TARGET_FILE:mpi_distributed> ${punch} 300 1 formulation.kind=total formulation.hourglass=1)
  ulsph_mpi_test("TL cylinder with the hourglass force over neighbour lists on 2 ranks x 2 threads is bitwise one process" 2
    $<TARGET_FILE:mpi_distributed> ${cyl} 30 2 discretization.spacing=0.08 formulation.hourglass=1 discretization.pair_loops=csr)
  ulsph_mpi_test("the stabilized punch with its tool on 3 ranks is bitwise one process" 3
    $<TARGET_FILE:mpi_distributed> ${punch} 300 1 formulation.kind=stabilized)
  ulsph_mpi_test("the rings scene (quadratic Hessian form) with wall contact on 2 ranks x 2 threads keeps and remakes its parts, bitwise one process" 2
    $<TARGET_FILE:mpi_distributed> --remade ${rings} 300 2)
  ulsph_mpi_test("stabilized rings (paper form) on 3 ranks are bitwise one process" 3
    $<TARGET_FILE:mpi_distributed> ${rings} 100 1 formulation.hessian=paper)
  ulsph_mpi_test("the quadratic form in 3-D (cylinder) on 2 ranks x 2 threads is bitwise one process" 2
    $<TARGET_FILE:mpi_distributed> ${cyl} 12 2 discretization.spacing=0.08 formulation.kind=stabilized formulation.hessian=quadratic formulation.update_every=4)
  ulsph_mpi_test("UL cylinder on 8 ranks makes its parts anew at updates and is bitwise one process" 8
    $<TARGET_FILE:mpi_distributed> ${cyl} 20 1 discretization.spacing=0.08 formulation.kind=updated formulation.update_every=5)
  ulsph_mpi_test("the quadratic form in 3-D (cylinder) on 4 ranks is bitwise one process" 4
    $<TARGET_FILE:mpi_distributed> ${cyl} 8 1 discretization.spacing=0.08 formulation.kind=stabilized formulation.hessian=quadratic formulation.update_every=4)
  ulsph_mpi_test("the stabilized plate on 1 rank (one part, no ghosts) is bitwise one process" 1
    $<TARGET_FILE:mpi_distributed> ${plate} 20 1 discretization.spacing=0.002 formulation.kind=stabilized formulation.update_every=3)
  ulsph_mpi_test("particles that change owner at re-partitions keep one process's bits (punch on 5 ranks)" 5
    $<TARGET_FILE:mpi_distributed> --rebalance ${punch} 30 1 formulation.kind=stabilized)
  # A time step twice the stable one inverts a particle at step 4, after the first reference update.
  ulsph_mpi_test("the stabilized punch going unstable on 2 ranks stops every rank with the one-process message" 2
    $<TARGET_FILE:mpi_distributed> --fail ${punch} 1 formulation.kind=stabilized formulation.update_every=3
      discretization.spacing=0.0005 discretization.dt=2e-5)
  # The C API of the distributed engine (ulsph_mpi.h) against the one-process C API, and its
  # refusals, on 2 and 3 ranks.
  add_executable(c_api_mpi mpi/c_api_mpi.cpp)
  target_link_libraries(c_api_mpi PRIVATE ulsph::c_mpi ulsph::c ulsph_warnings)
  foreach(ranks 2 3)
    add_test(NAME "mpi: the C API on ${ranks} ranks, each passing its own particles, is bitwise one process's and refuses a wrong argument on every rank"
      COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${ranks} ${MPIEXEC_PREFLAGS} $<TARGET_FILE:c_api_mpi>
              ${MPIEXEC_POSTFLAGS})
    set_tests_properties("mpi: the C API on ${ranks} ranks, each passing its own particles, is bitwise one process's and refuses a wrong argument on every rank"
      PROPERTIES TIMEOUT 120 LABELS mpi ENVIRONMENT "${ulsph_mpi_env}" PASS_REGULAR_EXPRESSION "c_api_mpi: ${ranks} ranks, 0 failures")
  endforeach()
  # The hosts of examples/ on 2 ranks, built against the installed package (tests/installed): each
  # rank's own particles against the same particles of a one-process run, bitwise. The Python host
  # says it skips when mpi4py is missing (ctest reports it skipped).
  set(c_cantilever_mpi "examples: a C host's cantilever on 2 ranks through ulsph_mpi.h, each rank its own particles, is bitwise one process's")
  set(python_host_mpi "examples: a Python host on 2 ranks through libulsph_c_mpi.so and mpi4py's comm.py2f() is bitwise one process's")
  add_test(NAME ${c_cantilever_mpi}
    COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} 2 ${MPIEXEC_PREFLAGS} ${examples_bin}/cantilever_mpi ${MPIEXEC_POSTFLAGS})
  add_test(NAME ${python_host_mpi}
    COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} 2 ${MPIEXEC_PREFLAGS} /usr/bin/python3 ${MPIEXEC_POSTFLAGS}
      ${PROJECT_SOURCE_DIR}/examples/python_host.py --mpi ${installed}/prefix/lib/libulsph_c.so
      ${installed}/prefix/lib/libulsph_c_mpi.so ${cyl} discretization.spacing=0.08 scene.end_time=0.05)
  set_tests_properties(${c_cantilever_mpi} ${python_host_mpi} PROPERTIES FIXTURES_REQUIRED installed TIMEOUT 120
    LABELS mpi ENVIRONMENT "${ulsph_mpi_env}")
  set_tests_properties(${python_host_mpi} PROPERTIES SKIP_REGULAR_EXPRESSION "skipping the two-rank run")
  # The command line under the launcher: the same history bytes as one process, and frames (a
  # .pvtu per frame, a piece per rank) that VTK reads as the one-process frames, bitwise after
  # ordering by body index (mpi/check_pvtu.py); a completed and a failed run (exit 3 on every
  # rank, the failure in summary.json).
  function(ulsph_mpi_run_test name ranks code)
    string(REPLACE ";" "|" args "${ARGN}")
    string(MAKE_C_IDENTIFIER "${name}" dir)
    add_test(NAME "mpi: ${name}"
      COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:ulsph> -DMPIEXEC=${MPIEXEC_EXECUTABLE} -DRANKS=${ranks}
        -DEXPECT_CODE=${code} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/mpi_runs/${dir} "-DARGS=${args}"
        -DPYTHON=/usr/bin/python3 -DFRAME_CHECK=${CMAKE_CURRENT_SOURCE_DIR}/mpi/check_pvtu.py
        -P ${CMAKE_CURRENT_SOURCE_DIR}/mpi/compare_run.cmake)
    set_tests_properties("mpi: ${name}" PROPERTIES TIMEOUT 180 LABELS mpi ENVIRONMENT "${ulsph_mpi_env}")
  endfunction()
  if(TARGET ulsph)
    ulsph_mpi_run_test("ulsph run of the TL cylinder on 2 ranks writes one process's history and .pvtu frames VTK reads as one process's" 2 0
      run ${cyl} --set discretization.spacing=0.08 --set scene.end_time=0.2 --threads 1)
    ulsph_mpi_run_test("ulsph run of the TL plate on 3 ranks x 2 threads writes one process's history and .pvtu frames VTK reads as one process's" 3 0
      run ${plate} --set discretization.spacing=0.002 --set scene.end_time=0.05 --set output.frames=true --threads 2)
    ulsph_mpi_run_test("ulsph run of the TL punch on 2 ranks writes one process's history with the punch force and .pvtu frames VTK reads as one process's" 2 0
      run ${punch} --set formulation.kind=total --set discretization.spacing=0.0005 --set scene.end_time=0.002 --threads 1)
    ulsph_mpi_run_test("ulsph run of the stabilized punch on 2 ranks writes one process's history and .pvtu frames VTK reads as one process's" 2 0
      run ${punch} --set formulation.kind=stabilized --set scene.end_time=0.0005 --threads 1)
    ulsph_mpi_run_test("ulsph run of the rings scene on 2 ranks writes one process's history and .pvtu frames VTK reads as one process's" 2 0
      run ${rings} --set scene.end_time=0.002 --threads 1)
    ulsph_mpi_run_test("ulsph run of the UL cylinder on 3 ranks x 2 threads writes one process's history and .pvtu frames VTK reads as one process's" 3 0
      run ${cyl} --set discretization.spacing=0.08 --set scene.end_time=0.1 --set formulation.kind=updated --set formulation.update_every=5 --threads 2)
    ulsph_mpi_run_test("ulsph run of the TL cylinder on 8 ranks writes one process's history and .pvtu frames VTK reads as one process's" 8 0
      run ${cyl} --set discretization.spacing=0.08 --set scene.end_time=0.1 --threads 1)
    ulsph_mpi_run_test("ulsph run of the rings scene on 4 ranks writes one process's history and .pvtu frames VTK reads as one process's" 4 0
      run ${rings} --set scene.end_time=0.001 --threads 1)
    ulsph_mpi_run_test("ulsph run of the stabilized punch scene on 8 ranks writes one process's history and .pvtu frames VTK reads as one process's" 8 0
      run ${punch} --set scene.end_time=0.0003 --threads 1)
    ulsph_mpi_run_test("an unstable stabilized ulsph run on 3 ranks exits 3 with one process's history, frames and failure" 3 3
      run ${punch} --set formulation.kind=stabilized --set discretization.dt=2e-5 --threads 1)
    ulsph_mpi_run_test("an unstable ulsph run on 2 ranks exits 3 with one process's history, frames and failure" 2 3
      run ${cyl} --set discretization.spacing=0.08 --set discretization.dt=0.004 --threads 1)
    add_test(NAME "mpi: a signal to the launcher ends every rank at one step with a final row, frame and an interrupted summary"
      COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/mpi/check_interrupt_mpi.py ${MPIEXEC_EXECUTABLE}
        $<TARGET_FILE:ulsph> ${cyl} ${CMAKE_CURRENT_BINARY_DIR}/mpi_runs)
    set_tests_properties("mpi: a signal to the launcher ends every rank at one step with a final row, frame and an interrupted summary"
      PROPERTIES TIMEOUT 180 LABELS mpi ENVIRONMENT "${ulsph_mpi_env}")
    add_test(NAME "mpi: a rank that cannot write its piece of a frame fails every rank with exit 4 before the frame is listed"
      COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/mpi/check_full_disk_mpi.py ${MPIEXEC_EXECUTABLE}
        $<TARGET_FILE:ulsph> ${cyl} ${CMAKE_CURRENT_BINARY_DIR}/mpi_runs)
    set_tests_properties("mpi: a rank that cannot write its piece of a frame fails every rank with exit 4 before the frame is listed"
      PROPERTIES TIMEOUT 120 LABELS mpi ENVIRONMENT "${ulsph_mpi_env}")
    # The estimate per rank: printed first, bounding the largest part, its ghosts and each
    # rank's peak memory; the guard refuses a run over the limit per rank (exit 2, nothing written).
    add_test(NAME "mpi: ulsph run on 3 ranks prints its estimate per rank, which bounds each rank's peak, and the guard refuses a run over the limit per rank"
      COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/mpi/check_estimate_mpi.py ${MPIEXEC_EXECUTABLE}
        $<TARGET_FILE:ulsph> ${cyl} ${CMAKE_CURRENT_BINARY_DIR}/mpi_runs)
    set_tests_properties("mpi: ulsph run on 3 ranks prints its estimate per rank, which bounds each rank's peak, and the guard refuses a run over the limit per rank"
      PROPERTIES TIMEOUT 180 LABELS "mpi;no_sanitize" ENVIRONMENT "${ulsph_mpi_env}")
    # A run on 2 ranks refused with exit 2 and `text` before it writes anything (its --out folder absent).
    function(ulsph_mpi_refused name text folder)
      string(REPLACE ";" "|" sets "${ARGN}")
      set(out ${CMAKE_CURRENT_BINARY_DIR}/mpi_runs/${folder})
      add_test(NAME "mpi: ${name}"
        COMMAND ${CMAKE_COMMAND} -DPROGRAM=${MPIEXEC_EXECUTABLE} -DEXPECT_CODE=2 "-DEXPECT_TEXT=cannot run on 2 ranks: ${text}"
          "-DARGS=-n|2|$<TARGET_FILE:ulsph>|run|${cyl}|${sets}|--out|${out}"
          -DEXPECT_ABSENT=${out} -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
      set_tests_properties("mpi: ${name}" PROPERTIES TIMEOUT 60 LABELS mpi ENVIRONMENT "${ulsph_mpi_env}")
    endfunction()
    ulsph_mpi_refused("ulsph run of the filtered reference on 2 ranks is refused before it writes anything"
      "the filtered reference" refused
      --set formulation.kind=stabilized --set formulation.reference=filtered)
    ulsph_mpi_refused("ulsph run of the stabilized operator with the hourglass force on 2 ranks is refused before it writes anything"
      "formulation.hourglass on the stabilized operator" refused_hourglass
      --set formulation.kind=stabilized --set formulation.update_every=0 --set formulation.hourglass=1)
  endif()
else()
  # Skipped with a message (ctest prints it as "Not Run" / skipped, not as a pass).
  add_test(NAME "mpi: skipped, this build has no MPI (tools/setup installs Open MPI, or ULSPH_MPI=OFF)"
    COMMAND ${CMAKE_COMMAND} -E echo "MPI is absent from this build: the MPI tests are skipped")
  set_tests_properties("mpi: skipped, this build has no MPI (tools/setup installs Open MPI, or ULSPH_MPI=OFF)"
    PROPERTIES SKIP_REGULAR_EXPRESSION "MPI tests are skipped" LABELS mpi)
endif()
