// What the benches that run the real daemons (soak, load) share: their files read while the
// daemons write them, free ports, waiting for a log line. Private to fls-bench.
#pragma once

#include <chrono>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <string>

#include "fls/common/status.h"
#include "fls/demo/child_process.h"

namespace fls::bench {

// A number as the daemons' flags take it (shortest round-trip form).
std::string Fmt(double v);
// "" while the file is not there yet (a daemon still starting).
std::string ReadTextOrEmpty(const std::string& path);
// {} while the file is missing or half-written by a daemon killed mid-mission.
nlohmann::json ReadJsonOrEmpty(const std::string& path);
// The unsigned number at `path` in `j`, 0 where it is missing.
uint64_t Num(const nlohmann::json& j, std::initializer_list<const char*> path);
// A port free on loopback now, below the ephemeral range and not given before by this process
// (the daemons are told it before fls-link-sim binds it).
Result<unsigned> FreePort();
// Waits until the file at `path` (a daemon's log) holds `text`; Unavailable, naming the file,
// if the process ends first or `timeout` passes.
Status WaitForLine(const std::string& path, const std::string& text, demo::ChildProcess& p,
                   std::chrono::seconds timeout);

}  // namespace fls::bench
