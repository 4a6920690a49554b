// LinkClient, the daemons' end of the link, against the real fls-link-sim process on loopback:
// the modem's hello and packet grants, the reliable transport through a lossy medium, and a
// client killed mid-transfer and started again on its state directory.
#include "fls/common/link_client.h"

#include <gtest/gtest.h>

#include <chrono>
#include <map>
#include <memory>
#include <random>
#include <string>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/envelope.h"
#include "fls/common/log.h"
#include "fls/demo/child_process.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

constexpr double kWarp = 50.0;

// A partial mosaic envelope with `image_bytes` of random image: what fls-subsea sends.
std::vector<uint8_t> Mosaic(uint64_t id, size_t image_bytes, bool detail = false) {
  std::mt19937 rng(static_cast<uint32_t>(id));
  wire::PartialMosaic p;
  p.set_id(id);
  p.set_detail(detail);
  std::string image(image_bytes, '\0');
  for (auto& c : image) c = static_cast<char>(rng());
  p.set_image(image);
  return MakeEnvelope(1, kVesselId, id, wire::KIND_PARTIAL_MOSAIC, 0.0, p);
}

std::vector<uint8_t> Command(uint64_t id) {
  wire::Command c;
  c.set_id(id);
  return MakeEnvelope(kVesselId, 1, id, wire::KIND_COMMAND, 0.0, c);
}

uint64_t IdOf(const std::vector<uint8_t>& envelope) {
  auto e = ParseEnvelope(envelope);
  EXPECT_TRUE(e.ok());
  return e.ok() ? e->message_id() : 0;
}

class LinkClientOverLinkSim : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::TempDir("link_client");
    auto link = demo::ChildProcess::Start(
        test::BinDir() + "/fls-link-sim",
        {"--subsea-port", "0", "--topside-port", "0", "--modem", "micromodem-rate5", "--loss",
         "0.2", "--seed", "3", "--warp", std::to_string(kWarp), "--live-stats", "0"},
        dir_ + "/link.out", dir_ + "/link.log");
    ASSERT_TRUE(link.ok()) << link.status().ToString();
    link_ = std::make_unique<demo::ChildProcess>(std::move(*link));
    ASSERT_TRUE(
        demo::ReadLinkSimPorts(dir_ + "/link.out", *link_, &subsea_port_, &topside_port_).ok());
  }
  void TearDown() override {
    if (link_) link_->Stop(std::chrono::milliseconds(3000));
  }

  std::unique_ptr<LinkClient> Client(unsigned port, const std::string& state,
                                     std::map<uint64_t, std::vector<uint8_t>>* got,
                                     uint64_t* duplicates) {
    LinkClient::Options o;
    o.port = port;
    o.reconnect_interval_s = 0.5;
    o.transport.state_dir = state;
    auto c = std::make_unique<LinkClient>(io_, clock_, o);
    Status s = c->Start({[got, duplicates](std::vector<uint8_t> payload) {
                           if (!got->emplace(IdOf(payload), payload).second) ++*duplicates;
                         },
                         nullptr, nullptr, nullptr});
    EXPECT_TRUE(s.ok()) << s.ToString();
    return c;
  }

  // Runs the loop until `done`, at most `wall_s` seconds.
  bool RunUntil(const std::function<bool()>& done, double wall_s) {
    const auto end = std::chrono::steady_clock::now() +
                     std::chrono::milliseconds(static_cast<int64_t>(wall_s * 1000));
    while (!done() && std::chrono::steady_clock::now() < end) {
      io_.run_for(std::chrono::milliseconds(20));
      io_.restart();
    }
    return done();
  }

  std::string dir_;
  std::unique_ptr<demo::ChildProcess> link_;
  unsigned subsea_port_ = 0, topside_port_ = 0;
  boost::asio::io_context io_;
  WarpedClock clock_{kWarp};
};

TEST_F(LinkClientOverLinkSim, EveryMessageArrivesOnceThroughLossAndASenderRestart) {
  std::map<uint64_t, std::vector<uint8_t>> at_topside, at_subsea;
  uint64_t dup_topside = 0, dup_subsea = 0;
  auto topside = Client(topside_port_, dir_ + "/topside_state", &at_topside, &dup_topside);
  auto subsea = Client(subsea_port_, dir_ + "/subsea_state", &at_subsea, &dup_subsea);
  std::map<uint64_t, std::vector<uint8_t>> sent_up, sent_down;
  for (uint64_t id = 1; id <= 4; ++id) {
    sent_up[id] = Mosaic(id, 12000);
    ASSERT_TRUE(subsea->Send(sent_up[id]).ok());
  }
  sent_down[1] = Command(1);
  ASSERT_TRUE(topside->Send(sent_down[1]).ok());
  ASSERT_TRUE(RunUntil([&] { return subsea->mode() == "packets"; }, 10));
  EXPECT_EQ(subsea->transport()->packet_bytes(), 2048u);

  // Two mosaics in, then the vehicle's process dies without a word and starts again.
  ASSERT_TRUE(RunUntil([&] { return at_topside.size() >= 2; }, 60))
      << LinkClientJson(*subsea).dump() << "\n"
      << LinkClientJson(*topside).dump();
  subsea.reset();
  subsea = Client(subsea_port_, dir_ + "/subsea_state", &at_subsea, &dup_subsea);
  EXPECT_GT(subsea->transport()->stats().messages_restored, 0u);
  sent_up[5] = Mosaic(5, 500);
  ASSERT_TRUE(subsea->Send(sent_up[5]).ok());

  ASSERT_TRUE(RunUntil(
      [&] { return at_topside.size() == sent_up.size() && at_subsea.size() == sent_down.size(); },
      120))
      << at_topside.size() << " of " << sent_up.size() << " up, " << at_subsea.size() << " of "
      << sent_down.size() << " down; see " << dir_ << "/link.log";
  EXPECT_EQ(at_topside, sent_up);
  EXPECT_EQ(at_subsea, sent_down);
  EXPECT_EQ(dup_topside, 0u);
  EXPECT_EQ(dup_subsea, 0u);
  // The losses were real and repaired by retransmission.
  ASSERT_TRUE(RunUntil([&] { return subsea->pending_messages() == 0; }, 60));
  EXPECT_GT(subsea->transport()->sender()->stats().fragments_retransmitted +
                topside->transport()->sender()->stats().fragments_retransmitted,
            0u);
}

TEST_F(LinkClientOverLinkSim, ACommandOvertakesAMosaicAlreadyInTransfer) {
  std::map<uint64_t, std::vector<uint8_t>> at_topside, at_subsea;
  uint64_t dups = 0;
  auto topside = Client(topside_port_, "", &at_topside, &dups);
  auto subsea = Client(subsea_port_, "", &at_subsea, &dups);
  ASSERT_TRUE(RunUntil([&] { return topside->mode() == "packets"; }, 10));
  // The vessel sends a detail mosaic (say, a chart) and then, a moment later, a command.
  ASSERT_TRUE(topside->Send(Mosaic(1, 100000, /*detail=*/true)).ok());
  RunUntil([] { return false; }, 0.3);
  ASSERT_TRUE(topside->Send(Command(2)).ok());
  ASSERT_TRUE(RunUntil([&] { return at_subsea.contains(2); }, 60));
  EXPECT_FALSE(at_subsea.contains(1));  // ~50 packets: still on its way.
  ASSERT_TRUE(RunUntil([&] { return at_subsea.contains(1); }, 120));
}

}  // namespace
}  // namespace fls
