#include "fls/topside/fleet.h"

#include <google/protobuf/text_format.h>

#include <filesystem>
#include <map>
#include <set>

#include "fls/common/cli.h"
#include "fls/common/config_util.h"
#include "fls/proto/wire.pb.h"

namespace fls::topside {

namespace {

Status Bad(const std::string& message) { return Status::InvalidArgument(message); }

// The commands of a CommandScript file as text-format strings, so that a vehicle's config
// carries the station's file and its own in one `command` list.
Status AppendCommandsFile(const std::string& path, config::TopsideConfig* out) {
  if (path.empty()) return Status::Ok();
  wire::CommandScript script;
  if (Status s = LoadTextConfig(path, &script); !s.ok()) return s;
  for (const auto& c : script.command()) {
    // As it is (ConfigToText would fill in defaults, every member of the action's oneof).
    std::string text;
    google::protobuf::TextFormat::PrintToString(c, &text);
    out->add_command(std::move(text));
  }
  return Status::Ok();
}

}  // namespace

bool ValidVehicleName(const std::string& name) {
  if (name.empty() || name.size() > 32) return false;
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

Result<std::vector<VehicleSetup>> FleetFromConfig(const config::TopsideConfig& config) {
  const std::string state_dir =
      config.state_dir().empty() ? config.out_dir() + "/state" : config.state_dir();
  std::vector<VehicleSetup> fleet;
  if (config.vehicle_size() == 0) {
    VehicleSetup one{"", config};
    one.config.set_state_dir(state_dir);
    one.config.clear_stats_json();
    fleet.push_back(std::move(one));
    return fleet;
  }
  if (config.vehicle_size() > kMaxVehicles) {
    return Bad("vehicle: " + std::to_string(config.vehicle_size()) + " vehicles, at most " +
               std::to_string(kMaxVehicles));
  }
  std::map<std::string, std::string> endpoints, keys;  // -> the vehicle that has it.
  for (int i = 0; i < config.vehicle_size(); ++i) {
    const config::TopsideVehicle& v = config.vehicle(i);
    const std::string where = "vehicle " + std::to_string(i + 1) + " '" + v.name() + "'";
    if (!ValidVehicleName(v.name())) {
      return Bad(where + ": name must be 1..32 of A-Z a-z 0-9 _ -");
    }
    for (const auto& f : fleet) {
      if (f.name == v.name()) return Bad(where + ": the name is used twice");
    }
    if (!v.link().has_port()) return Bad(where + ": link.port is required (each its own link)");
    VehicleSetup setup{v.name(), config};
    config::TopsideConfig& c = setup.config;
    c.clear_vehicle();
    c.clear_stats_json();
    c.mutable_link()->MergeFrom(v.link());
    if (c.link().port() < 1 || c.link().port() > 65535) {
      return Bad(where + ": link.port must be 1..65535");
    }
    const std::string endpoint = c.link().host() + ":" + std::to_string(c.link().port());
    if (auto [it, fresh] = endpoints.emplace(endpoint, v.name()); !fresh) {
      return Bad(where + ": link " + endpoint + " is vehicle '" + it->second + "''s too");
    }
    if (c.link().has_key_file()) {
      std::error_code ec;
      auto canonical = std::filesystem::weakly_canonical(c.link().key_file(), ec);
      const std::string key = ec ? c.link().key_file() : canonical.string();
      if (auto [it, fresh] = keys.emplace(key, v.name()); !fresh) {
        return Bad(where + ": key file " + c.link().key_file() + " is vehicle '" + it->second +
                   "''s too; each vehicle needs a key of its own (fls-key generate FILE)");
      }
    }
    c.clear_commands_file();
    if (Status s = AppendCommandsFile(config.commands_file(), &c); !s.ok()) return s;
    for (const auto& text : v.command()) c.add_command(text);
    if (Status s = AppendCommandsFile(v.commands_file(), &c); !s.ok()) {
      return Bad(where + ": " + s.message());
    }
    c.set_memory_budget_mb(config.memory_budget_mb() / config.vehicle_size());
    c.set_out_dir(config.out_dir() + "/" + v.name());
    c.set_state_dir(state_dir + "/" + v.name());
    fleet.push_back(std::move(setup));
  }
  return fleet;
}

Result<config::TopsideVehicle> ParseVehicleFlag(const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos) return Bad("'" + text + "' is not NAME=HOST:PORT[,key=FILE]");
  config::TopsideVehicle v;
  v.set_name(text.substr(0, eq));
  if (!ValidVehicleName(v.name())) {
    return Bad("'" + v.name() + "': a vehicle name is 1..32 of A-Z a-z 0-9 _ -");
  }
  std::string rest = text.substr(eq + 1);
  const auto comma = rest.find(',');
  const std::string endpoint = rest.substr(0, comma);
  std::string host, error;
  unsigned port = 0;
  if (!ParseHostPort(endpoint, &host, &port, &error)) return Bad("'" + text + "': " + error);
  v.mutable_link()->set_host(host);
  v.mutable_link()->set_port(port);
  if (comma != std::string::npos) {
    const std::string option = rest.substr(comma + 1);
    if (option.rfind("key=", 0) != 0 || option.size() == 4) {
      return Bad("'" + text + "': after the endpoint only key=FILE");
    }
    v.mutable_link()->set_key_file(option.substr(4));
  }
  return v;
}

}  // namespace fls::topside
