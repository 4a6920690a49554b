# Helpers shared by every folder: one line per library, executable or test.

# Warnings for our own code only (never for generated or third-party code).
function(fls_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12 reports a false overlap in std::string's operator+ at -O2 (PR105651).
    target_compile_options(${target} PRIVATE -Wno-restrict)
  endif()
  if(FLS_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# fls_library(NAME SOURCES... DEPS PUBLIC_DEPS... PRIVATE_DEPS ...)
# A library whose public headers live in include/ and private code in src/.
function(fls_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                     PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_compile_features(${name} PUBLIC cxx_std_20)
  target_link_libraries(${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  fls_warnings(${name})
endfunction()

# fls_executable(NAME SOURCES... DEPS ...): a thin main, landing in build/bin/.
function(fls_executable name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS})
  fls_warnings(${name})
endfunction()

# fls_test(NAME [THREADED] SOURCES... DEPS ...): a GoogleTest binary registered with ctest.
# THREADED: its tests run code on more than one thread (in the test or in a process it starts);
# they get the ctest label "threaded", and the target fls_threaded_tests builds them: what
# scripts/sanitize runs under ThreadSanitizer (docs/testing.md).
function(fls_test name)
  cmake_parse_arguments(ARG "THREADED" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} fls_test_support GTest::gtest GTest::gtest_main)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  fls_test_warnings(${name})
  if(ARG_THREADED)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30 PROPERTIES LABELS threaded)
    if(NOT TARGET fls_threaded_tests)
      add_custom_target(fls_threaded_tests)
    endif()
    add_dependencies(fls_threaded_tests ${name})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30)
  endif()
endfunction()

# The warnings of test code (suites, fuzz targets): ours, but for false ones of GCC's.
function(fls_test_warnings target)
  fls_warnings(${target})
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12 reports false array-bounds and stringop-overflow/overread
    # errors inside libstdc++ for test code that builds vectors of computed sizes.
    target_compile_options(${target} PRIVATE -Wno-array-bounds -Wno-stringop-overflow
                           -Wno-stringop-overread)
  endif()
endfunction()
