# fls-bench: benchmarks (speed and memory are measured here, never in unit tests).
fls_library(fls_bench SOURCES src/sim_bench.cc PUBLIC_DEPS fls_sim fls_common)
fls_executable(fls-bench SOURCES app/main.cc DEPS fls_bench)
