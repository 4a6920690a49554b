# FLS_LINKER: the linker every executable of the build is linked with, as -fuse-ld=NAME (lld,
# mold, gold, bfd). Empty, the default, keeps the compiler's own (GNU ld). scripts/sanitize sets
# lld for the ASan build, whose ~40 executables are each linked against big instrumented static
# libraries (docs/testing.md, "How long it takes"). A linker the compiler cannot use is reported
# and the default kept, so that a machine without it still builds.
set(FLS_LINKER "" CACHE STRING "Linker for -fuse-ld= (lld, mold, gold; empty: the default)")

if(FLS_LINKER)
  include(CheckLinkerFlag)
  check_linker_flag(CXX "-fuse-ld=${FLS_LINKER}" FLS_LINKER_WORKS_${FLS_LINKER})
  if(FLS_LINKER_WORKS_${FLS_LINKER})
    add_link_options("-fuse-ld=${FLS_LINKER}")
    message(STATUS "fls: linking with ${FLS_LINKER}")
  else()
    message(WARNING "FLS_LINKER=${FLS_LINKER}: the compiler cannot link with it; using the "
                    "default linker")
  endif()
endif()
