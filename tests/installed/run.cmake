# Installs the built package into a private prefix, then configures (once) and builds
# tests/installed against it with find_package(ulsph): the examples and the documentation's
# snippets. The project is a Debug build, the engine the build tree's (Release): a Debug host of a
# Release engine, as a user's would be. The engine's own compiler and linker flags go along (the
# sanitizer build's flags must reach the hosts too).
set(prefix ${WORK_DIR}/prefix)
string(REPLACE "|" ";" docs "${DOCS}")
file(REMOVE_RECURSE ${WORK_DIR})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix} --config ${CONFIG}
  RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "install failed: ${rc}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${WORK_DIR}/build -DCMAKE_PREFIX_PATH=${prefix}
  -DCMAKE_BUILD_TYPE=Debug "-DCMAKE_CXX_FLAGS=${CXX_FLAGS}" "-DCMAKE_C_FLAGS=${CXX_FLAGS}"
  "-DCMAKE_EXE_LINKER_FLAGS=${LINKER_FLAGS}" -DULSPH_EXAMPLES_DIR=${EXAMPLES_DIR} "-DULSPH_SNIPPET_DOCS=${docs}"
  "-DULSPH_SNIPPET_ARGS=${SNIPPET_ARGS}" -DULSPH_C_LIBRARY=${prefix}/lib/libulsph_c.so
  "-DULSPH_PYTHON_PRELOAD=${PYTHON_PRELOAD}" -DULSPH_SNIPPETS_STANDALONE=${STANDALONE}
  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(rc)
  message(FATAL_ERROR "configure failed:\n${out}\n${err}")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${WORK_DIR}/build --parallel 2
  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(rc)
  message(FATAL_ERROR "build failed:\n${out}\n${err}")
endif()
file(STRINGS ${WORK_DIR}/build/snippets/snippets.txt snippets)
list(LENGTH snippets n)
message(STATUS "installed in ${prefix}; examples and ${n} snippets built in ${WORK_DIR}/build")
