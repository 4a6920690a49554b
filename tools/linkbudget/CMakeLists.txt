# fls-linkbudget: link-budget sweeps (bit rate x loss x publishing policy) to CSV and plots.
fls_library(fls_linkbudget
  SOURCES src/sweep.cc
  PUBLIC_DEPS fls_common
  PRIVATE_DEPS fls_subsea fls_link_sim opencv_imgproc opencv_imgcodecs)
fls_executable(fls-linkbudget SOURCES app/main.cc DEPS fls_linkbudget)
