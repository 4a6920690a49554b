# FLS_SANITIZE: the sanitizers every target of the build is compiled and linked with, e.g.
# "address,undefined" or "thread" (GCC or clang; docs/testing.md). Empty, the default, changes
# nothing. Use a build folder of its own, as scripts/sanitize does (build-asan/, build-tsan/):
# every object of the build, generated code included, must be compiled the same way.
set(FLS_SANITIZE "" CACHE STRING
    "Sanitizers for every target: address,undefined or thread (empty: none)")

if(FLS_SANITIZE)
  if(FLS_FUZZ)
    message(FATAL_ERROR "FLS_SANITIZE and FLS_FUZZ do not mix: FLS_FUZZ brings its own "
                        "sanitizers; configure a build folder for each")
  endif()
  string(REPLACE "," ";" fls_sanitizers "${FLS_SANITIZE}")
  foreach(s IN LISTS fls_sanitizers)
    if(NOT s MATCHES "^(address|undefined|thread|leak)$")
      message(FATAL_ERROR "FLS_SANITIZE: unknown sanitizer '${s}' in '${FLS_SANITIZE}' "
                          "(address, undefined, leak or thread, comma-separated)")
    endif()
  endforeach()
  if("thread" IN_LIST fls_sanitizers AND ("address" IN_LIST fls_sanitizers OR
                                          "leak" IN_LIST fls_sanitizers))
    message(FATAL_ERROR "FLS_SANITIZE: thread cannot be combined with address or leak "
                        "('${FLS_SANITIZE}'); build them in separate folders")
  endif()
  # Frame pointers for the reports' stack traces; UBSan stops at the first finding, so that a
  # test fails on it instead of printing a line nobody reads.
  add_compile_options(-fsanitize=${FLS_SANITIZE} -fno-omit-frame-pointer)
  if("undefined" IN_LIST fls_sanitizers)
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
  add_link_options(-fsanitize=${FLS_SANITIZE})
  message(STATUS "fls: sanitizers ${FLS_SANITIZE}")
endif()
