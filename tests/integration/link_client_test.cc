// LinkClient, the daemons' end of the link, against the real fls-link-sim process on loopback:
// the modem's hello and packet grants, the reliable transport through a lossy medium, and a
// client killed mid-transfer and started again on its state directory.
#include "fls/common/link_client.h"

#include <gtest/gtest.h>

#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <random>
#include <string>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/envelope.h"
#include "fls/common/framed_connection.h"
#include "fls/common/framing.h"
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

// A stand-in for the modem: whatever listens on the daemon's link port, here announcing the
// packets the test chooses (a forged or mismatched hello), in-process on loopback.
class FakeModem {
 public:
  explicit FakeModem(boost::asio::io_context& io)
      : acceptor_(io, {boost::asio::ip::make_address("127.0.0.1"), 0}) {
    Accept();
  }
  unsigned port() const { return acceptor_.local_endpoint().port(); }
  // The hello each new connection gets: "packets" of `packet_bytes`.
  void Announce(uint32_t packet_bytes) { packet_bytes_ = packet_bytes; }
  int connections = 0;
  int closed_by_client = 0;
  int frames_from_client = 0;  // Anything but control messages: whole frames or packets.

 private:
  void Accept() {
    acceptor_.async_accept([this](boost::system::error_code ec, boost::asio::ip::tcp::socket s) {
      if (ec) return;
      ++connections;
      auto c = FramedConnection::Create(std::move(s), 1 << 20);
      c->Start({[this](std::vector<uint8_t>) { ++frames_from_client; }, nullptr,
                [this](const std::string&) { ++closed_by_client; },
                [this](uint8_t flags, std::vector<uint8_t>) {
                  if (flags != kFrameModemControl) ++frames_from_client;
                }});
      wire::ModemControl control;
      control.mutable_hello()->set_mode("packets");
      control.mutable_hello()->set_packet_bytes(packet_bytes_);
      control.mutable_hello()->set_preset("forged");
      control.mutable_hello()->set_bitrate_bps(1e12);
      control.set_grant_packets(4);
      const std::string bytes = control.SerializeAsString();
      c->Send(std::span(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()),
              kFrameModemControl);
      connections_.push_back(c);
      Accept();
    });
  }
  boost::asio::ip::tcp::acceptor acceptor_;
  uint32_t packet_bytes_ = 2048;
  std::vector<std::shared_ptr<FramedConnection>> connections_;
};

class LinkClientAgainstAFakeModem : public ::testing::Test {
 protected:
  LinkClient::Options OptionsFor(const FakeModem& modem, bool sealed) {
    LinkClient::Options o;
    o.port = modem.port();
    o.reconnect_interval_s = 0.05;
    o.refused_retry_s = 0.05;
    if (sealed) {
      o.transport.key = link::GenerateKey();  // Its counters in memory only: enough here.
      o.transport.tag_bytes = 16;
    }
    return o;
  }
  void RunUntil(const std::function<bool()>& done) {
    for (int i = 0; i < 2000 && !done(); ++i) {
      io_.run_for(std::chrono::milliseconds(5));
      io_.restart();
    }
  }
  boost::asio::io_context io_;
  WarpedClock clock_{1.0};
};

TEST_F(LinkClientAgainstAFakeModem, AForgedHelloOfOneBytePacketsIsRefusedCountedAndNothingIsSent) {
  FakeModem modem(io_);
  modem.Announce(1);
  LinkClient client(io_, clock_, OptionsFor(modem, /*sealed=*/false));
  int connected = 0;
  ASSERT_TRUE(client.Start({nullptr, nullptr, [&] { ++connected; }, nullptr}).ok());
  ASSERT_TRUE(client.Send(Mosaic(1, 400)).ok());
  // Refused, the connection dropped and tried again: each hello refused in turn.
  RunUntil([&] { return client.hellos_refused() >= 2; });
  EXPECT_GE(client.hellos_refused(), 2u);
  EXPECT_GE(modem.connections, 2);
  EXPECT_EQ(connected, 0) << "a refused hello counts as a link up";
  EXPECT_EQ(modem.frames_from_client, 0) << "something was sent through the forged modem";
  EXPECT_NE(client.link_problem().find("1-byte"), std::string::npos) << client.link_problem();
  EXPECT_EQ(client.pending_messages(), 1u);
  EXPECT_EQ(client.messages_undeliverable(), 1u);
  EXPECT_FALSE(client.modem_bitrate_bps().has_value()) << "a refused hello set the bit rate";
  const nlohmann::json j = LinkClientJson(client);
  EXPECT_EQ(j["mode"], "refused");
  EXPECT_EQ(j["messages_framed"], 0);
  EXPECT_EQ(j["messages_undeliverable"], 1);
  EXPECT_GE(j["hellos_refused"].get<int>(), 2);
  // A real modem at last: the problem clears and the message goes as packets.
  modem.Announce(2048);
  RunUntil([&] { return connected > 0 && modem.frames_from_client > 0; });
  EXPECT_EQ(client.mode(), "packets");
  EXPECT_EQ(client.link_problem(), "");
  EXPECT_GT(modem.frames_from_client, 0);
  EXPECT_EQ(LinkClientJson(client)["messages_framed"], 0);
  client.Stop();
}

TEST_F(LinkClientAgainstAFakeModem, ThirtyTwoBytePacketsWithTheFullTagAreRefusedNamingBoth) {
  // fls-link-sim --modem fsk-80bps announces 32-byte packets; the default tag is 16 bytes.
  FakeModem modem(io_);
  modem.Announce(32);
  LinkClient client(io_, clock_, OptionsFor(modem, /*sealed=*/true));
  ASSERT_TRUE(client.Start({}).ok());
  for (uint64_t id = 1; id <= 3; ++id) ASSERT_TRUE(client.Send(Mosaic(id, 200)).ok());
  RunUntil([&] { return client.hellos_refused() >= 1; });
  ASSERT_GE(client.hellos_refused(), 1u);
  EXPECT_NE(client.link_problem().find("32-byte"), std::string::npos) << client.link_problem();
  EXPECT_NE(client.link_problem().find("16-byte tags"), std::string::npos) << client.link_problem();
  EXPECT_EQ(client.messages_undeliverable(), 3u);
  EXPECT_EQ(modem.frames_from_client, 0);
  EXPECT_EQ(LinkClientJson(client)["messages_framed"], 0);
  client.Stop();
}

}  // namespace
}  // namespace fls
