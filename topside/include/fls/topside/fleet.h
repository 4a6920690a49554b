// A station for a fleet: the per-vehicle configs of fls-topside's vehicles, each a whole
// TopsideConfig for one Station (its link, key, commands, out_dir/NAME and state_dir/NAME), so
// that one process keeps several global mosaics apart (docs/console.md "Several vehicles").
#pragma once

#include <string>
#include <vector>

#include "fls/common/status.h"
#include "fls/proto/config.pb.h"

namespace fls::topside {

struct VehicleSetup {
  std::string name;              // "" for the one vehicle of a station without a fleet.
  config::TopsideConfig config;  // For Station::Create; state_dir set, stats_json cleared.
};

// At most this many vehicles per station.
constexpr int kMaxVehicles = 64;

// A vehicle name is 1..32 of A-Z a-z 0-9 _ -.
bool ValidVehicleName(const std::string& name);

// The vehicles of a station's config (which passed ValidateConfig). No `vehicle` entries: the
// one vehicle on `link`, in out_dir and state_dir (default out_dir/state) as before. With
// entries: each vehicle's link is the station's merged with its own; its commands are the
// station's (command and commands_file, for every vehicle) then its own; its files go in
// out_dir/NAME and STATE/NAME. InvalidArgument names the vehicle and field: a bad or repeated
// name, a port missing, two vehicles on one endpoint or sharing a key file (each vehicle has a
// key of its own), a commands file that does not parse.
Result<std::vector<VehicleSetup>> FleetFromConfig(const config::TopsideConfig& config);

// Parses --vehicle NAME=HOST:PORT[,key=FILE] into a TopsideVehicle; the error names the part.
Result<config::TopsideVehicle> ParseVehicleFlag(const std::string& text);

}  // namespace fls::topside
