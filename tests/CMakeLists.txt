find_package(doctest REQUIRED)
include(doctest)

add_library(ulsph_test_main OBJECT test_main.cpp)
target_link_libraries(ulsph_test_main PUBLIC doctest::doctest)

set(ULSPH_TESTS kernels neighbours thread_pool pipeline corrections deformation conservation determinism scene failure stabilization updated contact material diagnostics probes)
foreach(name IN LISTS ULSPH_TESTS)
  add_executable(test_${name} test_${name}.cpp)
  target_link_libraries(test_${name} PRIVATE ulsph::engine ulsph_test_main ulsph_warnings)
  target_include_directories(test_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(test_${name} PRIVATE ULSPH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  doctest_discover_tests(test_${name} TEST_PREFIX "${name}: ")
endforeach()

# The command-line program's errors and exit codes.
if(TARGET ulsph)
  add_test(NAME "cli: missing scene file is a clear error"
    COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:ulsph> -DEXPECT_CODE=2
      "-DEXPECT_TEXT=no_such.toml: cannot read the scene file \\(no such file\\)"
      -DARGS=run|no_such.toml -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
  add_test(NAME "cli: bad --set value names the key"
    COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:ulsph> -DEXPECT_CODE=2
      "-DEXPECT_TEXT=key 'material.density' \\(from --set\\): expected a positive number, got the string"
      "-DARGS=run|${PROJECT_SOURCE_DIR}/scenes/bending_cylinder.toml|--set|material.density=heavy"
      -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
  add_test(NAME "cli: unstable run exits 3 naming particle, step and time"
    COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:ulsph> -DEXPECT_CODE=3
      "-DEXPECT_TEXT=run failed: step [0-9]+, t = [0-9.e-]+ s: particle [0-9]+ at"
      "-DARGS=run|${PROJECT_SOURCE_DIR}/scenes/bending_cylinder.toml|--set|discretization.spacing=0.08|--set|discretization.dt=0.004|--set|output.frames=false|--out|${CMAKE_CURRENT_BINARY_DIR}/cli_unstable"
      -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
  add_test(NAME "cli: a short cylinder run completes"
    COMMAND ${CMAKE_COMMAND} -DPROGRAM=$<TARGET_FILE:ulsph> -DEXPECT_CODE=0
      "-DEXPECT_TEXT=completed: [0-9]+ particles"
      "-DARGS=run|${PROJECT_SOURCE_DIR}/scenes/bending_cylinder.toml|--set|discretization.spacing=0.08|--set|scene.end_time=0.05|--threads|2|--out|${CMAKE_CURRENT_BINARY_DIR}/cli_short"
      -P ${CMAKE_CURRENT_SOURCE_DIR}/expect_exit.cmake)
endif()

# A consumer project builds against the installed package and runs a few steps.
add_test(NAME "consumer: find_package(ulsph) from an installed tree"
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
    -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/consumer -DCONFIG=$<CONFIG>
    -P ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.cmake)
set_tests_properties("consumer: find_package(ulsph) from an installed tree" PROPERTIES TIMEOUT 600)

# VTU frames decode and agree with history.csv (Debian's python3 with numpy, from tools/setup).
if(TARGET ulsph AND EXISTS /usr/bin/python3)
  add_test(NAME "frames: VTU frames decode and agree with history.csv"
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_frames.py ${CMAKE_CURRENT_BINARY_DIR}/cli_short)
  set_tests_properties("frames: VTU frames decode and agree with history.csv" PROPERTIES
    FIXTURES_REQUIRED short_run)
  set_tests_properties("cli: a short cylinder run completes" PROPERTIES FIXTURES_SETUP short_run)
endif()

# The engine's corrections match the numpy reference of ../shared on its 12 x 12 grid.
add_executable(dump_weights_2d dump_weights_2d.cpp)
target_link_libraries(dump_weights_2d PRIVATE ulsph::engine ulsph_warnings)
set(ULSPH_SHARED_REFERENCE ${PROJECT_SOURCE_DIR}/../shared/reference/stabilization_2d.py)
if(EXISTS /usr/bin/python3 AND EXISTS ${ULSPH_SHARED_REFERENCE})
  add_test(NAME "reference: C++ weights match stabilization_2d.py on its 12 x 12 grid"
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_reference_2d.py $<TARGET_FILE:dump_weights_2d>
      ${ULSPH_SHARED_REFERENCE})
else()
  message(WARNING "../shared/reference/stabilization_2d.py not found: the numpy cross-check is not registered")
endif()
