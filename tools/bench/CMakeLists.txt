# fls-bench: benchmarks (speed and memory are measured here, never in unit tests).
fls_library(fls_bench
  SOURCES src/atr_bench.cc src/link_bench.cc src/load_bench.cc src/mosaic_bench.cc src/process_support.cc src/reduction_bench.cc src/registration_bench.cc src/resume_bench.cc src/sim_bench.cc src/soak_bench.cc
  PUBLIC_DEPS fls_sim fls_subsea fls_common fls_link_sim fls_demo
  PRIVATE_DEPS opencv_imgproc)
fls_executable(fls-bench SOURCES app/main.cc DEPS fls_bench)
# The link suite starts the fls-link-sim built beside it.
add_dependencies(fls-bench fls-link-sim)
# The soak starts the three daemons built beside it.
add_dependencies(fls-bench fls-subsea fls-topside)
