#include "fls/topside/fleet.h"

#include <gtest/gtest.h>

#include <fstream>

#include "fls/testing/test_support.h"
#include "fls/topside/station.h"

namespace fls::topside {
namespace {

config::TopsideConfig StationConfig(const std::string& out) {
  config::TopsideConfig c;
  c.set_out_dir(out);
  c.mutable_link()->set_port(4002);
  c.mutable_link()->set_tag_bytes(12);
  c.set_stats_json(out + "/stats.json");
  return c;
}

config::TopsideVehicle Vehicle(const std::string& name, unsigned port) {
  config::TopsideVehicle v;
  v.set_name(name);
  v.mutable_link()->set_port(port);
  return v;
}

TEST(Fleet, WithoutVehiclesTheOneVehicleKeepsItsFilesWhereTheyWere) {
  auto fleet = FleetFromConfig(StationConfig("/o"));
  ASSERT_OK(fleet);
  ASSERT_EQ(fleet->size(), 1u);
  EXPECT_EQ(fleet->at(0).name, "");
  EXPECT_EQ(fleet->at(0).config.out_dir(), "/o");
  EXPECT_EQ(fleet->at(0).config.state_dir(), "/o/state");
  EXPECT_EQ(fleet->at(0).config.link().port(), 4002u);
}

TEST(Fleet, EachVehicleGetsItsOwnLinkFilesAndTheStationsCommandsThenItsOwn) {
  const std::string dir = test::TempDir("fleet");
  const std::string script = dir + "/every.pb.txt";
  std::ofstream(script) << "command { set_tilt { tilt_deg: 12 } }\n";
  config::TopsideConfig c = StationConfig(dir);
  c.set_state_dir(dir + "/st");
  c.add_command("set_range { range_m: 40 }");
  c.set_commands_file(script);
  c.set_memory_budget_mb(64);
  *c.add_vehicle() = Vehicle("auv-1", 4101);
  config::TopsideVehicle b = Vehicle("asv_2", 4102);
  b.mutable_link()->set_host("10.0.0.2");
  b.mutable_link()->set_key_file(dir + "/b.key");
  b.add_command("set_range { range_m: 25 }");
  *c.add_vehicle() = b;
  auto fleet = FleetFromConfig(c);
  ASSERT_OK(fleet);
  ASSERT_EQ(fleet->size(), 2u);
  const config::TopsideConfig& one = fleet->at(0).config;
  const config::TopsideConfig& two = fleet->at(1).config;
  EXPECT_EQ(fleet->at(1).name, "asv_2");
  EXPECT_EQ(one.out_dir(), dir + "/auv-1");
  EXPECT_EQ(two.state_dir(), dir + "/st/asv_2");
  EXPECT_EQ(one.link().host(), "127.0.0.1");
  EXPECT_EQ(one.link().port(), 4101u);
  EXPECT_EQ(two.link().host(), "10.0.0.2");
  EXPECT_EQ(two.link().tag_bytes(), 12u);  // The station's, merged.
  EXPECT_FALSE(one.link().has_key_file());
  EXPECT_EQ(two.link().key_file(), dir + "/b.key");
  EXPECT_EQ(one.vehicle_size(), 0);
  EXPECT_TRUE(one.stats_json().empty());  // The station writes one for all.
  EXPECT_EQ(two.memory_budget_mb(), 32);  // The station's budget, shared.
  auto commands_one = LoadCommands(one);
  auto commands_two = LoadCommands(two);
  ASSERT_OK(commands_one);
  ASSERT_OK(commands_two);
  ASSERT_EQ(commands_one->size(), 2u);
  EXPECT_EQ(commands_one->at(0).set_range().range_m(), 40);
  EXPECT_EQ(commands_one->at(1).set_tilt().tilt_deg(), 12);
  ASSERT_EQ(commands_two->size(), 3u);
  EXPECT_EQ(commands_two->at(2).set_range().range_m(), 25);
}

TEST(Fleet, RefusesBadNamesRepeatsSharedEndpointsAndSharedKeysNamingTheVehicle) {
  auto error = [](const std::vector<config::TopsideVehicle>& vs) {
    config::TopsideConfig c = StationConfig("/o");
    for (const auto& v : vs) *c.add_vehicle() = v;
    auto fleet = FleetFromConfig(c);
    return fleet.ok() ? std::string("ok") : fleet.status().message();
  };
  EXPECT_EQ(error({Vehicle("a", 1), Vehicle("b", 2)}), "ok");
  EXPECT_NE(error({Vehicle("", 1)}).find("vehicle 1 '': name must be"), std::string::npos);
  EXPECT_NE(error({Vehicle("a/b", 1)}).find("name must be"), std::string::npos);
  EXPECT_NE(error({Vehicle(std::string(33, 'x'), 1)}).find("name must be"), std::string::npos);
  EXPECT_NE(error({Vehicle("a", 1), Vehicle("a", 2)}).find("vehicle 2 'a': the name is used"),
            std::string::npos);
  EXPECT_NE(error({Vehicle("a", 1), Vehicle("b", 1)}).find("127.0.0.1:1 is vehicle 'a''s too"),
            std::string::npos);
  config::TopsideVehicle no_port;
  no_port.set_name("c");
  EXPECT_NE(error({no_port}).find("'c': link.port is required"), std::string::npos);
  config::TopsideVehicle a = Vehicle("a", 1), b = Vehicle("b", 2);
  a.mutable_link()->set_key_file("/k/./one.key");
  b.mutable_link()->set_key_file("/k/one.key");
  EXPECT_NE(error({a, b}).find("'b': key file /k/one.key is vehicle 'a''s too"), std::string::npos)
      << error({a, b});
  // A station's --key-file alone would give every vehicle the same key.
  config::TopsideConfig c = StationConfig("/o");
  c.mutable_link()->set_key_file("/k/all.key");
  *c.add_vehicle() = Vehicle("a", 1);
  *c.add_vehicle() = Vehicle("b", 2);
  EXPECT_FALSE(FleetFromConfig(c).ok());
}

TEST(Fleet, ParsesTheVehicleFlagAndNamesWhatIsWrong) {
  auto v = ParseVehicleFlag("auv-1=10.1.1.1:4100,key=/keys/auv-1.key");
  ASSERT_OK(v);
  EXPECT_EQ(v->name(), "auv-1");
  EXPECT_EQ(v->link().host(), "10.1.1.1");
  EXPECT_EQ(v->link().port(), 4100u);
  EXPECT_EQ(v->link().key_file(), "/keys/auv-1.key");
  auto plain = ParseVehicleFlag("b=127.0.0.1:5");
  ASSERT_OK(plain);
  EXPECT_FALSE(plain->link().has_key_file());
  EXPECT_NE(ParseVehicleFlag("127.0.0.1:5").status().message().find("NAME=HOST:PORT"),
            std::string::npos);
  EXPECT_NE(ParseVehicleFlag("a b=h:5").status().message().find("vehicle name"), std::string::npos);
  EXPECT_NE(ParseVehicleFlag("a=h:0").status().message().find("1..65535"), std::string::npos);
  EXPECT_NE(ParseVehicleFlag("a=h:5,tag=8").status().message().find("only key=FILE"),
            std::string::npos);
  EXPECT_FALSE(ParseVehicleFlag("a=h:5,key=").ok());
}

TEST(Fleet, AMemoryBudgetWithoutAStateDirectoryIsRefusedNotSpilledAtTheRoot) {
  config::TopsideConfig c = StationConfig("/o");
  c.set_memory_budget_mb(8);
  auto station = Station::Create(c);
  ASSERT_FALSE(station.ok());
  EXPECT_NE(station.status().message().find("state_dir"), std::string::npos);
  // As fls-topside makes it, through the fleet: its state directory set, spilling there.
  auto fleet = FleetFromConfig(c);
  ASSERT_OK(fleet);
  EXPECT_EQ(fleet->at(0).config.state_dir(), "/o/state");
}

}  // namespace
}  // namespace fls::topside
