# Fuzz targets (docs/fuzzing.md), one <name>_fuzz.cc each, defining LLVMFuzzerTestOneInput.
# In every build, <name>_fuzz_replay runs the target on its committed corpus
# (corpus/<name>/) under ctest. With FLS_FUZZ (clang), <name>_fuzz is the libFuzzer binary, in
# fuzz/ of the build folder; `fls_fuzz` builds the quick ones (scripts/fuzz), `fls_fuzz_all`
# every one.
add_custom_target(fls_fuzz)
add_custom_target(fls_fuzz_all)
add_dependencies(fls_fuzz_all fls_fuzz)

# fls_fuzz_target(NAME [QUICK] DEPS ...): QUICK ones run in CI (scripts/fuzz); most need only
# fls_codecs (and the console's small fls_console_access), so build in a minute.
function(fls_fuzz_target name)
  cmake_parse_arguments(ARG "QUICK" "" "DEPS" ${ARGN})
  set(source ${CMAKE_CURRENT_SOURCE_DIR}/${name}_fuzz.cc)
  add_executable(${name}_fuzz_replay ${source} replay_main.cc)
  target_link_libraries(${name}_fuzz_replay PRIVATE ${ARG_DEPS})
  set_target_properties(${name}_fuzz_replay PROPERTIES RUNTIME_OUTPUT_DIRECTORY
                        ${CMAKE_BINARY_DIR}/tests)
  fls_test_warnings(${name}_fuzz_replay)
  if(FLS_BUILD_TESTS)
    add_test(NAME FuzzCorpus.${name}
             COMMAND ${name}_fuzz_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  endif()
  if(FLS_FUZZ)
    add_executable(${name}_fuzz ${source})
    target_link_libraries(${name}_fuzz PRIVATE ${ARG_DEPS})
    target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
    set_target_properties(${name}_fuzz PROPERTIES RUNTIME_OUTPUT_DIRECTORY
                          ${CMAKE_BINARY_DIR}/fuzz)
    fls_test_warnings(${name}_fuzz)
    if(ARG_QUICK)
      add_dependencies(fls_fuzz ${name}_fuzz)
    else()
      add_dependencies(fls_fuzz_all ${name}_fuzz)
    endif()
  endif()
endfunction()

fls_fuzz_target(frame_decoder QUICK DEPS fls_codecs)
fls_fuzz_target(reassembler QUICK DEPS fls_codecs)
fls_fuzz_target(recording_reader QUICK DEPS fls_codecs)
fls_fuzz_target(oculus_reader QUICK DEPS fls_codecs)
fls_fuzz_target(command_decoder QUICK DEPS fls_codecs)
fls_fuzz_target(seal_open QUICK DEPS fls_codecs)
fls_fuzz_target(console_request QUICK DEPS fls_console_access)
fls_fuzz_target(console_input DEPS fls_topside)
fls_fuzz_target(vehicle_command DEPS fls_subsea)
fls_fuzz_target(partial_intake QUICK DEPS fls_topside)

# Writes the generated seeds of every target: fls-fuzz-seeds tests/fuzz/corpus.
add_executable(fls-fuzz-seeds make_seeds.cc)
target_link_libraries(fls-fuzz-seeds PRIVATE fls_codecs)
target_include_directories(fls-fuzz-seeds PRIVATE ${PROJECT_SOURCE_DIR}/tests/support/include)
set_target_properties(fls-fuzz-seeds PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
fls_test_warnings(fls-fuzz-seeds)
