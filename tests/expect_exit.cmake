# Runs PROGRAM with ARGS and checks its exit code (EXPECT_CODE) and that its combined output
# matches the regular expression EXPECT_TEXT. ARGS separates the arguments with |.
string(REPLACE "|" ";" ARGS "${ARGS}")
execute_process(COMMAND ${PROGRAM} ${ARGS} RESULT_VARIABLE code OUTPUT_VARIABLE out ERROR_VARIABLE err)
set(all "${out}${err}")
if(NOT code EQUAL EXPECT_CODE)
  message(FATAL_ERROR "exit code ${code}, expected ${EXPECT_CODE}\n${all}")
endif()
if(NOT all MATCHES "${EXPECT_TEXT}")
  message(FATAL_ERROR "output does not match '${EXPECT_TEXT}':\n${all}")
endif()

# EXPECT_ABSENT (optional): a path the program must not have created.
if(DEFINED EXPECT_ABSENT AND EXISTS "${EXPECT_ABSENT}")
  message(FATAL_ERROR "${EXPECT_ABSENT} exists: the program wrote it")
endif()
message(STATUS "ok: exit ${code}\n${all}")
