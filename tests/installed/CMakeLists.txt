# Everything a user builds against the installed package, in one project configured once: the
# hosts of examples/ and every C, C++ and Python block of docs/embedding.md, docs/mpi.md and README.md (each a
# complete translation unit: compiled, and run when it has a main; Python byte-compiled and run).
# A block of the MPI part (ulsph::comm, ulsph::c_mpi) is built when the package has it and run on
# 2 ranks; a package without MPI skips it.
cmake_minimum_required(VERSION 3.20)
project(ulsph_installed LANGUAGES C CXX)

set(ULSPH_EXAMPLES_DIR "" CACHE PATH "the examples/ folder")
set(ULSPH_SNIPPET_DOCS "" CACHE STRING "Markdown files whose code blocks are compiled")
set(ULSPH_SNIPPET_ARGS "" CACHE STRING "arguments of every snippet program")
set(ULSPH_C_LIBRARY "" CACHE FILEPATH "the installed libulsph_c.so, for the Python blocks")
set(ULSPH_PYTHON_PRELOAD "" CACHE STRING "LD_PRELOAD of the Python blocks (the ASan runtime in a sanitizer build)")
# Each C++ block as its own translation unit (proves its #include lines are complete), or all of
# them in one (unity.cpp: a parse of Eigen and the engine's headers is 2-4 s a translation unit
# here, most of the time this project takes). tools/test uses one, tools/test --sanitize the other.
option(ULSPH_SNIPPETS_STANDALONE "compile every C++ block as its own translation unit" ON)

add_subdirectory(${ULSPH_EXAMPLES_DIR} examples)

find_package(ulsph 0.1 REQUIRED COMPONENTS engine io c OPTIONAL_COMPONENTS comm c_mpi)
# A package built with MPI gives its MPI part, and one built without it none of it.
if(ulsph_HAVE_MPI AND NOT (TARGET ulsph::comm AND TARGET ulsph::c_mpi))
  message(FATAL_ERROR "the package was built with MPI but find_package(ulsph) gave no ulsph::comm or ulsph::c_mpi")
elseif(NOT ulsph_HAVE_MPI AND (TARGET ulsph::comm OR TARGET ulsph::c_mpi))
  message(FATAL_ERROR "the package was built without MPI but find_package(ulsph) gave an MPI target")
endif()
# Open MPI's switches for the runs on 2 ranks (tests/CMakeLists.txt says why).
set(ulsph_mpi_env OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
    OMPI_MCA_hwloc_base_binding_policy=none)
# ulsph::engine asks its hosts for Eigen and Threads, nothing else (no toml++, xtl, xsimd, zlib).
get_target_property(engine_links ulsph::engine INTERFACE_LINK_LIBRARIES)
list(FILTER engine_links EXCLUDE REGEX "^(\\$<LINK_ONLY:>|Eigen3::Eigen|Threads::Threads)$")
if(engine_links)
  message(FATAL_ERROR "ulsph::engine links more than Eigen and Threads: ${engine_links}")
endif()
find_package(OpenMP COMPONENTS CXX)
find_package(Python3 REQUIRED COMPONENTS Interpreter)

set(dir ${CMAKE_CURRENT_BINARY_DIR}/snippets)
execute_process(COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/extract_snippets.py ${dir} ${ULSPH_SNIPPET_DOCS}
  RESULT_VARIABLE rc)
if(rc)
  message(FATAL_ERROR "extracting the snippets failed")
endif()
enable_testing()
function(ulsph_snippet_links target)
  target_link_libraries(${target} PRIVATE ulsph::io)
  if(OpenMP_CXX_FOUND)
    target_link_libraries(${target} PRIVATE OpenMP::OpenMP_CXX)
  endif()
endfunction()
if(NOT ULSPH_SNIPPETS_STANDALONE)
  add_executable(snippets_unity ${dir}/unity.cpp)
  ulsph_snippet_links(snippets_unity)
endif()
file(STRINGS ${dir}/snippets.txt snippets)
foreach(line IN LISTS snippets)
  string(REPLACE "|" ";" fields "${line}")
  list(GET fields 0 file)
  list(GET fields 1 lang)
  list(GET fields 2 has_main)
  list(GET fields 3 where)
  list(GET fields 4 mpi)
  if(mpi AND NOT TARGET ulsph::comm)
    message(STATUS "${where}: a block of the MPI part, which this package does not have: not built")
    continue()
  endif()
  string(REGEX REPLACE "[.].*$" "" target "snippet_${file}")
  if(lang STREQUAL "python")
    add_test(NAME "snippet ${where} (Python)" COMMAND ${Python3_EXECUTABLE} ${dir}/${file} ${ULSPH_C_LIBRARY})
    if(ULSPH_PYTHON_PRELOAD)
      # CPython is not built with ASan: its runtime must come first, and the interpreter's own
      # allocations at exit are not the library's leaks.
      set_tests_properties("snippet ${where} (Python)" PROPERTIES
        ENVIRONMENT "LD_PRELOAD=${ULSPH_PYTHON_PRELOAD};ASAN_OPTIONS=detect_leaks=0")
    endif()
    set_tests_properties("snippet ${where} (Python)" PROPERTIES LABELS snippet)
    continue()
  endif()
  string(REGEX REPLACE "[.].*$" "" name "${file}")
  if(lang STREQUAL "cpp" AND NOT ULSPH_SNIPPETS_STANDALONE AND NOT mpi)
    set(command snippets_unity ${name})
  elseif(has_main)
    add_executable(${target} ${dir}/${file})
    set(command ${target})
  else()
    add_library(${target} OBJECT ${dir}/${file})
  endif()
  if(has_main AND mpi)
    add_test(NAME "snippet ${where} (2 ranks)" COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} 2 ${MPIEXEC_PREFLAGS}
      $<TARGET_FILE:${target}> ${MPIEXEC_POSTFLAGS} ${ULSPH_SNIPPET_ARGS} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
    set_tests_properties("snippet ${where} (2 ranks)" PROPERTIES LABELS snippet TIMEOUT 120 ENVIRONMENT "${ulsph_mpi_env}")
  elseif(has_main)
    add_test(NAME "snippet ${where}" COMMAND ${command} ${ULSPH_SNIPPET_ARGS} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
    set_tests_properties("snippet ${where}" PROPERTIES LABELS snippet)
  endif()
  if(NOT TARGET ${target})
    continue()
  elseif(lang STREQUAL "c")
    set_target_properties(${target} PROPERTIES C_STANDARD 11)
    target_link_libraries(${target} PRIVATE $<IF:$<BOOL:${mpi}>,ulsph::c_mpi,ulsph::c>)
  elseif(mpi)
    target_link_libraries(${target} PRIVATE ulsph::comm)
  else()
    ulsph_snippet_links(${target})
  endif()
endforeach()
