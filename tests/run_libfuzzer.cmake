# Runs the libFuzzer scene target for SECONDS on a fresh work corpus seeded with the shipped
# scenes (SEEDS); a crash, an uncaught exception, a sanitizer report or a leak fails the test.
file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR}/corpus ${WORK_DIR}/artifacts)
execute_process(COMMAND ${FUZZER} -max_total_time=${SECONDS} -seed=1 -rss_limit_mb=2048 -max_len=4096
    -print_final_stats=1 -artifact_prefix=${WORK_DIR}/artifacts/ ${WORK_DIR}/corpus ${SEEDS}
  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
string(REGEX MATCH "stat::number_of_executed_units: *[0-9]+" runs "${err}")
string(REGEX MATCH "#[0-9]+[^\n]*DONE[^\n]*" done "${err}")
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "libFuzzer found a problem (exit ${rc}); inputs in ${WORK_DIR}/artifacts\n${err}")
endif()
message(STATUS "ok: ${runs}\n${done}")
