// The station's bounds on what partial mosaics can make it hold: the operating area, a
// partial's size, and the exports of what it holds.
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>

#include "fls/common/envelope.h"
#include "fls/common/geo.h"
#include "fls/common/limits.h"
#include "fls/testing/test_support.h"
#include "fls/topside/station.h"

namespace fls::topside {
namespace {

constexpr double kCell = 0.2;

std::vector<uint8_t> Envelope(wire::MessageKind kind, const google::protobuf::MessageLite& m,
                              uint64_t id) {
  return MakeEnvelope(1, kVesselId, id, kind, 0.0, m);
}

// An 8 x 8 PNG partial whose top-left corner is at (easting, northing) of zone 31N.
wire::PartialMosaic PartialAt(uint64_t id, double easting_m, double northing_m,
                              double cell_m = kCell, int side = 8) {
  return test::ConstantPartial(id, static_cast<int64_t>(std::llround(easting_m / cell_m)),
                               static_cast<int64_t>(std::llround(-northing_m / cell_m)), side, side,
                               120, cell_m);
}

// The three partials of the adversarial trial: one real-looking, two across the zone.
void SendTrialPartials(Station& st) {
  Station::Outbox out;
  st.HandleMessage(Envelope(wire::KIND_PARTIAL_MOSAIC, PartialAt(1, 656000, 4773000), 1), 1, &out);
  st.HandleMessage(Envelope(wire::KIND_PARTIAL_MOSAIC, PartialAt(2, 200000, 9000000), 2), 2, &out);
  st.HandleMessage(Envelope(wire::KIND_PARTIAL_MOSAIC, PartialAt(3, 830000, 100), 3), 3, &out);
}

TEST(OperatingArea, PartialsFarFromTheFirstAreRefusedAndTheExportStaysSmall) {
  const std::string dir = test::TempDir("area_far");
  config::TopsideConfig c;
  c.set_out_dir(dir);
  auto st = Station::Create(c);
  ASSERT_OK(st);
  SendTrialPartials(**st);
  const StationCounters& n = (*st)->counters();
  EXPECT_EQ(n.partial_mosaics_received, 1u);
  EXPECT_EQ(n.partial_mosaics_refused, 2u);
  ASSERT_OK((*st)->Export(dir));
  const cv::Mat png = cv::imread(dir + "/global_mosaic.png", cv::IMREAD_UNCHANGED);
  EXPECT_EQ(png.cols, 8);
  EXPECT_EQ(png.rows, 8);
  EXPECT_EQ((*st)->StatsJson()["partial_mosaics_refused"], 2);
}

TEST(OperatingArea, ARefusedPartialIsAccountedForWhenTheMissionCompletes) {
  config::TopsideConfig c;
  c.set_out_dir(test::TempDir("area_complete"));
  auto st = Station::Create(c);
  ASSERT_OK(st);
  SendTrialPartials(**st);
  wire::VehicleStatus done;
  done.set_mission_state(wire::MISSION_COMPLETE);
  done.set_partial_mosaics_sent(3);
  Station::Outbox out;
  (*st)->HandleMessage(Envelope(wire::KIND_VEHICLE_STATUS, done, 4), 4, &out);
  EXPECT_TRUE((*st)->Complete());
}

TEST(OperatingArea, ARestartReplaysTheRefusedPartialsAndRefusesThemAgain) {
  const std::string dir = test::TempDir("area_restart");
  config::TopsideConfig c;
  c.set_out_dir(dir);
  const std::string log = dir + "/received.frames";
  {
    auto st = Station::Create(c);
    ASSERT_OK(st);
    ASSERT_OK((*st)->OpenLog(log));
    SendTrialPartials(**st);
  }
  auto st = Station::Create(c);
  ASSERT_OK(st);
  ASSERT_OK((*st)->OpenLog(log));
  EXPECT_EQ((*st)->counters().messages_restored, 3u);
  EXPECT_EQ((*st)->counters().partial_mosaics_received, 1u);
  EXPECT_EQ((*st)->counters().partial_mosaics_refused, 2u);
  ASSERT_OK((*st)->Export(dir));
}

TEST(OperatingArea, TheConfiguredCentreAndRadiusDecideAndTheMessageSaysWhy) {
  config::TopsideConfig c;
  c.set_out_dir(test::TempDir("area_configured"));
  // 43.1 N 3.0 E: on zone 31N's central meridian (E 500000).
  c.set_operating_area_lat_deg(43.1);
  c.set_operating_area_lon_deg(3.0);
  c.set_operating_area_radius_m(2000);
  ASSERT_OK(ValidateConfig(c));
  auto st = Station::Create(c);
  ASSERT_OK(st);
  auto centre = geo::LatLonToUtmInZone({43.1, 3.0}, 31, true);
  ASSERT_OK(centre);
  Station::Outbox out;
  // 1.5 km east of the centre: in; 2.5 km north: out, though it would be the first partial.
  (*st)->HandleMessage(Envelope(wire::KIND_PARTIAL_MOSAIC,
                                PartialAt(1, centre->easting_m, centre->northing_m + 2500), 1),
                       1, &out);
  (*st)->HandleMessage(Envelope(wire::KIND_PARTIAL_MOSAIC,
                                PartialAt(2, centre->easting_m + 1500, centre->northing_m), 2),
                       2, &out);
  EXPECT_EQ((*st)->counters().partial_mosaics_refused, 1u);
  EXPECT_EQ((*st)->counters().partial_mosaics_received, 1u);
}

TEST(OperatingArea, RefusesPartialsTooLargeOrTooCoarseForTheGrid) {
  config::TopsideConfig c;
  c.set_out_dir(test::TempDir("area_size"));
  c.set_cell_m(0.01);
  auto st = Station::Create(c);
  ASSERT_OK(st);
  Station::Outbox out;
  // 8 cells of 1 km: 8 km a side.
  (*st)->HandleMessage(
      Envelope(wire::KIND_PARTIAL_MOSAIC, PartialAt(1, 600000, 4700000, 1000.0), 1), 1, &out);
  // 2,000 cells of 2 m: 4 km, which onto 1 cm cells is 1.6e11 cells.
  (*st)->HandleMessage(
      Envelope(wire::KIND_PARTIAL_MOSAIC, PartialAt(2, 600000, 4700000, 2.0, 2000), 2), 2, &out);
  EXPECT_EQ((*st)->counters().partial_mosaics_refused, 2u);
  EXPECT_EQ((*st)->counters().partial_mosaics_received, 0u);
}

TEST(OperatingArea, ValidatesItsConfig) {
  config::TopsideConfig c;
  c.set_out_dir("out");
  c.set_operating_area_radius_m(0);
  EXPECT_FALSE(ValidateConfig(c).ok());
  c.set_operating_area_radius_m(limits::kMaxOperatingRadiusM * 2);
  EXPECT_FALSE(ValidateConfig(c).ok());
  c.set_operating_area_radius_m(1000);
  c.set_operating_area_lat_deg(10);
  const Status s = ValidateConfig(c);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("go together"), std::string::npos) << s.message();
}

TEST(StationLog, AMessageTheLogCannotKeepIsNotUsedSoThatItCanComeAgain) {
  const std::string dir = test::TempDir("station_log_full");
  config::TopsideConfig c;
  c.set_out_dir(dir);
  const std::string log = dir + "/received.frames";
  {
    auto st = Station::Create(c);
    ASSERT_OK(st);
    ASSERT_OK((*st)->OpenLog(log));
    Station::Outbox out;
    const auto first = Envelope(wire::KIND_PARTIAL_MOSAIC, PartialAt(1, 656000, 4773000), 1);
    const auto second = Envelope(wire::KIND_PARTIAL_MOSAIC, PartialAt(2, 656010, 4773000), 2);
    ASSERT_OK((*st)->HandleMessage(first, 1, &out));
    {
      test::FileSizeLimit full(std::filesystem::file_size(log));
      const Status s = (*st)->HandleMessage(second, 2, &out);
      EXPECT_EQ(s.code(), Status::Code::kIoError) << s.ToString();
    }
    EXPECT_EQ((*st)->counters().partial_mosaics_received, 1u);  // Not used: not kept.
    EXPECT_EQ((*st)->counters().log_errors, 1u);
    // The vehicle sends it again (the link did not acknowledge it); now there is room.
    ASSERT_OK((*st)->HandleMessage(second, 3, &out));
    EXPECT_EQ((*st)->counters().partial_mosaics_received, 2u);
  }
  auto st = Station::Create(c);
  ASSERT_OK(st);
  ASSERT_OK((*st)->OpenLog(log));
  EXPECT_EQ((*st)->counters().partial_mosaics_received, 2u);
}

}  // namespace
}  // namespace fls::topside
