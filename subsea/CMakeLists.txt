# fls-subsea: the vehicle's daemon and its rooms (source, projection, vehicle logic).
add_subdirectory(sim)
fls_library(fls_subsea
  SOURCES src/atr.cc src/helm.cc src/mission_executor.cc src/mission_log.cc src/nav_filter.cc
          src/offline.cc src/partial_policy.cc src/projector.cc src/registration.cc
          src/mission_snapshot.cc src/resumable_vehicle.cc src/subsea_app.cc
          src/vehicle.cc src/vehicle_state.cc
  PUBLIC_DEPS fls_common fls_proto fls_sim
  PRIVATE_DEPS zstd::libzstd_shared)
fls_executable(fls-subsea SOURCES app/main.cc DEPS fls_subsea)
