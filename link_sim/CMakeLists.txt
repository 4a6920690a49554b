# fls-link-sim: the acoustic channel between the two daemons.
fls_library(fls_link_sim
  SOURCES src/attacker.cc src/channel.cc src/relay.cc src/link_sim_app.cc src/loss_model.cc src/medium.cc
          src/modem_link.cc src/transport_run.cc
  PUBLIC_DEPS fls_common fls_proto nlohmann_json::nlohmann_json)
fls_executable(fls-link-sim SOURCES app/main.cc DEPS fls_link_sim)
