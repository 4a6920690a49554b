# fls-inspect: prints what a recording or an Oculus log holds, one JSON line per frame.
fls_library(fls_inspect
  SOURCES src/inspect.cc
  PUBLIC_DEPS fls_common)
fls_executable(fls-inspect SOURCES app/main.cc DEPS fls_inspect)
