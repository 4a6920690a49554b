# fls-demo: runs a whole mission on one machine.
fls_library(fls_demo
  SOURCES src/child_process.cc src/mission_runner.cc
  PUBLIC_DEPS fls_common fls_proto
  PRIVATE_DEPS fls_sim fls_link_sim)
fls_executable(fls-demo SOURCES app/main.cc DEPS fls_demo)
# The demo starts the daemons it finds beside itself.
add_dependencies(fls-demo fls-link-sim fls-subsea fls-topside)
