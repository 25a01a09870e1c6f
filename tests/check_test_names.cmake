# ctest names come from doctest_discover_tests, which splits a TEST_CASE name at ';' into two
# tests that match nothing and so pass without running. Fails on any such name.
file(GLOB sources ${SOURCE_DIR}/test_*.cpp ${SOURCE_DIR}/mpi/test_*.cpp)
set(bad "")
foreach(f IN LISTS sources)
  file(STRINGS ${f} lines REGEX "TEST_CASE\\(\"")
  foreach(line IN LISTS lines)
    # file(STRINGS) keeps a ';' of the line escaped as '\;'.
    if(line MATCHES ";")
      string(APPEND bad "\n  ${f}: ${line}")
    endif()
  endforeach()
endforeach()
if(bad)
  message(FATAL_ERROR "TEST_CASE names with ';' (ctest cannot run them):${bad}")
endif()
list(LENGTH sources n)
message(STATUS "${n} test sources, no ';' in TEST_CASE names")
