// fls-link-sim over a modem medium: ModemLink as pure logic over mission time, then the Relay
// over real sockets on loopback (io_context on the test thread, a warped clock).
#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>

#include <map>
#include <string>
#include <vector>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/config_util.h"
#include "fls/common/framed_connection.h"
#include "fls/common/framing.h"
#include "fls/common/link/arq.h"
#include "fls/common/link/packet.h"
#include "fls/link_sim/modem_link.h"
#include "fls/link_sim/relay.h"
#include "fls/proto/wire.pb.h"
#include "fls/testing/test_support.h"

namespace fls::link_sim {
namespace {

namespace asio = boost::asio;
using asio::ip::tcp;

// Model times are computed, not measured: they agree to rounding.
constexpr double kModelToleranceS = 1e-9;

std::vector<uint8_t> Bytes(const std::string& s) { return {s.begin(), s.end()}; }
std::string Text(const std::vector<uint8_t>& b) { return {b.begin(), b.end()}; }
std::string Text(const ModemLink::Arrival& a) { return Text(a.payload); }

config::LinkSimConfig ModemConfigFor(const std::string& preset) {
  config::LinkSimConfig c;
  c.set_subsea_port(0);
  c.set_topside_port(0);
  c.set_modem(preset);
  return c;
}

ModemLink MakeLink(const config::LinkSimConfig& c) {
  Result<MediumSettings> settings = MediumSettingsFromConfig(c);
  EXPECT_OK(settings);
  Result<ModemLink> link = ModemLink::Create(*settings, 1 << 20, 10000);
  EXPECT_OK(link);
  return std::move(*link);
}

// clean-5400: 5,400 bps, no preamble, 1,000 m at 1,500 m/s.
double CleanDeliveryS(size_t payload_bytes) {
  return static_cast<double>(payload_bytes + kFrameHeaderBytes) * 8.0 / 5400.0 + 1000.0 / 1500.0;
}

TEST(ModemLink, CleanLinkDeliversAFrameAtAirTimePlusDelay) {
  ModemLink link = MakeLink(ModemConfigFor("clean-5400"));
  const std::string payload(100, 'p');
  ASSERT_TRUE(link.OfferFrame(Seconds(0), End::kSubsea, Bytes(payload)));
  ASSERT_TRUE(link.NextEvent().has_value());
  const double expected_s = CleanDeliveryS(payload.size());
  EXPECT_TRUE(link.TakeFrames(Seconds(expected_s - 1e-3), End::kTopside).empty());
  auto frames = link.TakeFrames(Seconds(expected_s), End::kTopside);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(Text(frames[0]), payload);
  const ChannelStats s = link.frame_stats(End::kSubsea);
  EXPECT_EQ(s.frames_delivered, 1u);
  EXPECT_EQ(s.bytes_delivered, payload.size() + kFrameHeaderBytes);
  EXPECT_NEAR(s.max_latency_s, expected_s, kModelToleranceS);
}

TEST(ModemLink, ALargeFrameCrossesAsSeveralPacketsAndIsRejoined) {
  ModemLink link = MakeLink(ModemConfigFor("clean-5400"));
  std::string payload(5000, 'x');  // 5,016 framed bytes: packets of 2,048 + 2,048 + 920.
  for (size_t i = 0; i < payload.size(); ++i) payload[i] = static_cast<char>('a' + i % 26);
  ASSERT_TRUE(link.OfferFrame(Seconds(0), End::kSubsea, Bytes(payload)));
  const double expected_s = CleanDeliveryS(payload.size());
  auto frames = link.TakeFrames(Seconds(expected_s + kModelToleranceS), End::kTopside);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(Text(frames[0]), payload);
  EXPECT_EQ(link.medium().stats(End::kSubsea).packets_sent, 3u);
  EXPECT_NEAR(link.frame_stats(End::kSubsea).max_latency_s, expected_s, kModelToleranceS);
}

TEST(ModemLink, HalfDuplexDirectionsShareOneMedium) {
  ModemLink link = MakeLink(ModemConfigFor("clean-5400"));
  const std::string up(100, 'u'), down(20, 'd');
  ASSERT_TRUE(link.OfferFrame(Seconds(0), End::kSubsea, Bytes(up)));
  ASSERT_TRUE(link.OfferFrame(Seconds(0), End::kTopside, Bytes(down)));
  // The topside waits until the subsea packet has arrived (clean-5400 has no turnaround).
  const double up_s = CleanDeliveryS(up.size());
  const double down_s = up_s + CleanDeliveryS(down.size());
  EXPECT_EQ(link.TakeFrames(Seconds(up_s), End::kTopside).size(), 1u);
  EXPECT_TRUE(link.TakeFrames(Seconds(down_s - 1e-3), End::kSubsea).empty());
  auto frames = link.TakeFrames(Seconds(down_s + kModelToleranceS), End::kSubsea);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(Text(frames[0]), down);
  EXPECT_NEAR(link.frame_stats(End::kTopside).max_latency_s, down_s, kModelToleranceS);
}

TEST(ModemLink, CountsTheDaemonsPacketsPerMessageClassFromTheirHeaders) {
  config::LinkSimConfig c = ModemConfigFor("clean-5400");
  c.mutable_impairments()->set_loss_probability(0.3);
  c.mutable_impairments()->set_corruption_probability(0.1);
  ModemLink link = MakeLink(c);
  // What a vehicle's transport sends: mosaic fragments, status, an ACK of the vessel's data.
  auto data = [](uint8_t rank, size_t n) {
    return link::EncodePacket(link::DataPacket{.message_id = 7,
                                               .fragment_index = 0,
                                               .fragment_count = 1,
                                               .poll_id = 0,
                                               .payload = std::vector<uint8_t>(n, 1),
                                               .rank = rank});
  };
  const auto ack = link::EncodePacket(
      link::AckPacket{.echo_poll_id = 0, .hold_ms = 0, .more = false, .entries = {}});
  std::map<std::string, int> offered = {{"partial_mosaic", 0}, {"status", 0}, {"arq_ack", 0}};
  Seconds t(0);
  for (int i = 0; i < 60; ++i) {
    const int kind = i % 3;
    auto p = kind == 0   ? data(link::kRankPartialMosaic, 2000)
             : kind == 1 ? data(link::kRankStatus, 100)
                         : ack;
    ++offered[kind == 0 ? "partial_mosaic" : kind == 1 ? "status" : "arq_ack"];
    ASSERT_OK(link.OfferPacket(t, End::kSubsea, p));
    // One at a time, as the relay grants slots.
    while (auto next = link.NextEvent()) {
      t = std::max(t, *next);
      (void)link.TakeFrames(t, End::kTopside);
      if (link.medium().queued(End::kSubsea) == 0 && link.medium().in_flight(End::kSubsea) == 0)
        break;
    }
  }
  const auto j = link.MediumJson(t, End::kSubsea);
  const auto& classes = j["classes"];
  int lost = 0, corrupted = 0, delivered = 0;
  for (const auto& [name, n] : offered) {
    ASSERT_TRUE(classes.contains(name)) << name;
    const auto& k = classes[name];
    EXPECT_EQ(k["packets_offered"].get<int>(), n) << name;
    EXPECT_EQ(k["packets_lost"].get<int>() + k["packets_corrupted"].get<int>() +
                  k["packets_delivered"].get<int>(),
              n)
        << name;
    lost += k["packets_lost"].get<int>();
    corrupted += k["packets_corrupted"].get<int>();
    delivered += k["packets_delivered"].get<int>();
  }
  // The classes add up to the direction's own counts.
  EXPECT_EQ(lost, j["packets_lost"].get<int>());
  EXPECT_EQ(corrupted, j["packets_corrupted"].get<int>());
  EXPECT_EQ(delivered + corrupted, j["packets_delivered"].get<int>());
  EXPECT_GT(lost, 0);
  EXPECT_EQ(classes["status"]["bytes_delivered"].get<int>(),
            classes["status"]["packets_delivered"].get<int>() *
                static_cast<int>(data(link::kRankStatus, 100).size()));
  EXPECT_FALSE(classes.contains("command"));
}

TEST(ModemLink, FullDuplexDirectionsDoNotWait) {
  config::LinkSimConfig c = ModemConfigFor("clean-5400");
  c.set_full_duplex(true);
  ModemLink link = MakeLink(c);
  ASSERT_TRUE(link.OfferFrame(Seconds(0), End::kSubsea, Bytes(std::string(100, 'u'))));
  ASSERT_TRUE(link.OfferFrame(Seconds(0), End::kTopside, Bytes(std::string(20, 'd'))));
  EXPECT_EQ(link.TakeFrames(Seconds(CleanDeliveryS(20)), End::kSubsea).size(), 1u);
}

TEST(ModemLink, CorruptedPacketsAreBadFramesAndTheDecoderRecovers) {
  config::LinkSimConfig c = ModemConfigFor("clean-5400");
  c.mutable_impairments()->set_corruption_probability(0.3);
  c.set_seed(7);
  ModemLink link = MakeLink(c);
  constexpr int kFrames = 60;
  for (int i = 0; i < kFrames; ++i) {
    const std::string payload = "frame " + std::to_string(i) + std::string(80, '.');
    ASSERT_TRUE(link.OfferFrame(Seconds(0), End::kSubsea, Bytes(payload)));
  }
  std::vector<int> delivered;
  for (auto& f : link.TakeFrames(Seconds(1000), End::kTopside)) {
    const std::string text = Text(f);
    const int index = std::stoi(text.substr(6));
    EXPECT_EQ(text, "frame " + std::to_string(index) + std::string(80, '.'));  // Intact.
    delivered.push_back(index);
  }
  const ChannelStats s = link.frame_stats(End::kSubsea);
  const uint64_t corrupted = link.medium().stats(End::kSubsea).packets_corrupted;
  ASSERT_GT(corrupted, 0u);
  EXPECT_GE(s.frames_bad, 1u);
  EXPECT_EQ(s.frames_delivered, delivered.size());
  // Each frame is one packet: every intact packet is a good frame (the decoder resynchronises).
  EXPECT_EQ(delivered.size(), kFrames - corrupted);
  // Recovery: a frame after the first lost one still arrives.
  int first_missing = 0;
  while (first_missing < static_cast<int>(delivered.size()) &&
         delivered[static_cast<size_t>(first_missing)] == first_missing)
    ++first_missing;
  ASSERT_LT(first_missing, kFrames);
  EXPECT_GT(delivered.back(), first_missing);
}

TEST(ModemLink, AFullQueueDropsTheWholeFrame) {
  Result<MediumSettings> settings = MediumSettingsFromConfig(ModemConfigFor("clean-5400"));
  ASSERT_OK(settings);
  Result<ModemLink> link = ModemLink::Create(*settings, 1 << 20, 2);
  ASSERT_OK(link);
  ASSERT_TRUE(link->OfferFrame(Seconds(0), End::kSubsea, Bytes(std::string(3000, 'a'))));
  // The first packet is on air; one waits. Two more would overflow the queue of 2.
  EXPECT_FALSE(link->OfferFrame(Seconds(0), End::kSubsea, Bytes(std::string(3000, 'b'))));
  EXPECT_EQ(link->frame_stats(End::kSubsea).frames_dropped, 1u);
}

TEST(ModemLinkConfig, ValidationNamesTheField) {
  auto message = [](const config::LinkSimConfig& c) { return ValidateConfig(c).message(); };
  config::LinkSimConfig c = ModemConfigFor("no-such-modem");
  EXPECT_NE(message(c).find("modem"), std::string::npos) << message(c);
  EXPECT_NE(message(c).find("clean-5400"), std::string::npos) << message(c);

  c = ModemConfigFor("clean-5400");
  EXPECT_OK(ValidateConfig(c));
  c.mutable_impairments()->set_loss_probability(2);
  EXPECT_NE(message(c).find("impairments.loss_probability"), std::string::npos) << message(c);

  c = ModemConfigFor("clean-5400");
  c.mutable_impairments()->set_loss_probability(0.1);
  c.mutable_impairments()->set_bit_error_rate(1e-5);
  EXPECT_NE(message(c).find("impairments.bit_error_rate"), std::string::npos) << message(c);

  c = ModemConfigFor("clean-5400");
  c.mutable_impairments()->mutable_gilbert_elliott()->set_p_bad_to_good(0);
  EXPECT_NE(message(c).find("impairments.gilbert_elliott.p_bad_to_good"), std::string::npos)
      << message(c);

  c = ModemConfigFor("clean-5400");
  auto* p0 = c.mutable_impairments()->add_range_table();
  p0->set_range_m(500);
  auto* p1 = c.mutable_impairments()->add_range_table();
  p1->set_range_m(100);
  EXPECT_NE(message(c).find("impairments.range_table[1].range_m"), std::string::npos) << message(c);

  c = ModemConfigFor("clean-5400");
  auto* o = c.mutable_impairments()->add_outage();
  o->set_start_s(10);
  o->set_end_s(5);
  EXPECT_NE(message(c).find("impairments.outage[0].end_s"), std::string::npos) << message(c);

  c = ModemConfigFor("clean-5400");
  c.mutable_impairments()->set_corruption_probability(-0.1);
  EXPECT_NE(message(c).find("impairments.corruption_probability"), std::string::npos) << message(c);

  c = ModemConfigFor("clean-5400");
  c.set_delay_ms(100);
  EXPECT_NE(message(c).find("delay_ms"), std::string::npos) << message(c);

  c = ModemConfigFor("clean-5400");
  c.set_bitrate_bps(0);
  EXPECT_NE(message(c).find("bitrate_bps"), std::string::npos) << message(c);

  c = config::LinkSimConfig();  // No modem: impairments are a mistake, not ignored.
  c.mutable_impairments()->set_loss_probability(0.1);
  EXPECT_NE(message(c).find("impairments"), std::string::npos) << message(c);
  EXPECT_NE(message(c).find("modem"), std::string::npos) << message(c);
}

TEST(ModemLinkConfig, ConfigFieldsOverrideThePreset) {
  config::LinkSimConfig c = ModemConfigFor("micromodem-rate5");
  c.set_modem_distance_m(3000);
  c.set_full_duplex(true);
  Result<MediumSettings> s = MediumSettingsFromConfig(c);
  ASSERT_OK(s);
  EXPECT_EQ(s->modem.distance_m, 3000.0);
  EXPECT_TRUE(s->modem.full_duplex);
  EXPECT_EQ(s->modem.packet_bytes, 2048u);
  // Unset fields keep the preset's (the optical preset's 50 m is not the config's default).
  s = MediumSettingsFromConfig(ModemConfigFor("optical"));
  ASSERT_OK(s);
  EXPECT_EQ(s->modem.distance_m, 50.0);
}

// --print-config fills every default in; reading that back must mean the same link.
TEST(ModemLinkConfig, PrintedConfigReadsBackAsTheSameLink) {
  for (const std::string& preset : {std::string(), std::string("optical")}) {
    config::LinkSimConfig c = ModemConfigFor(preset);
    if (!preset.empty()) c.mutable_impairments()->set_loss_probability(0.25);
    ASSERT_OK(ValidateConfig(c));
    config::LinkSimConfig back;
    ASSERT_TRUE(google::protobuf::TextFormat::ParseFromString(ConfigToText(c), &back));
    ASSERT_TRUE(ValidateConfig(back).ok()) << ValidateConfig(back).message();
    EXPECT_FALSE(UsesModemFields(back) && preset.empty());
    if (preset.empty()) continue;
    Result<MediumSettings> s = MediumSettingsFromConfig(back);
    ASSERT_OK(s);
    EXPECT_EQ(s->modem.distance_m, 50.0);  // The preset's, not distance_m's default.
    EXPECT_GT(s->modem.bitrate_bps, 1e6);
    ASSERT_TRUE(std::holds_alternative<IidLoss>(s->impairments.loss));
    EXPECT_EQ(std::get<IidLoss>(s->impairments.loss).loss_probability, 0.25);
  }
}

class ModemRelayTest : public ::testing::Test {
 protected:
  std::shared_ptr<FramedConnection> Connect(unsigned port, std::vector<std::string>* received,
                                            std::vector<Seconds>* at = nullptr) {
    tcp::socket s(io_);
    s.connect({asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
    auto conn = FramedConnection::Create(std::move(s), 1 << 20);
    conn->Start({[this, received, at](std::vector<uint8_t> p) {
                   received->emplace_back(p.begin(), p.end());
                   if (at) at->push_back(clock_.Now());
                 },
                 nullptr, nullptr});
    return conn;
  }
  void RunUntil(const std::function<bool()>& done) {
    for (int i = 0; i < 2000 && !done(); ++i) {
      io_.run_for(std::chrono::milliseconds(5));
      io_.restart();
    }
  }
  void RunFor(int ms) {
    io_.run_for(std::chrono::milliseconds(ms));
    io_.restart();
  }
  static void Send(FramedConnection& c, const std::string& s) {
    c.Send(std::span(reinterpret_cast<const uint8_t*>(s.data()), s.size()));
  }
  asio::io_context io_;
  // Slow enough that a frame's 0.84 s of mission time is ~40 ms of wall time.
  WarpedClock clock_{20.0};
};

TEST_F(ModemRelayTest, CleanModemCarriesFramesIntactAtAirTimePlusDelay) {
  Relay relay(io_, clock_, ModemConfigFor("clean-5400"));
  ASSERT_OK(relay.Start());
  std::vector<std::string> at_subsea, at_topside;
  std::vector<Seconds> topside_times;
  auto subsea = Connect(relay.subsea_port(), &at_subsea);
  auto topside = Connect(relay.topside_port(), &at_topside, &topside_times);
  RunUntil([&] { return relay.StatsJson()["topside_connections"] == 1; });
  const std::string up(100, 'm'), down = "go back";
  const Seconds sent = clock_.Now();
  Send(*subsea, up);
  RunUntil([&] { return !at_topside.empty(); });
  Send(*topside, down);
  RunUntil([&] { return !at_subsea.empty(); });
  ASSERT_EQ(at_topside.size(), 1u);
  EXPECT_EQ(at_topside[0], up);
  ASSERT_EQ(at_subsea.size(), 1u);
  EXPECT_EQ(at_subsea[0], down);

  // The model's latency is exact; the observed one adds loopback and timer jitter, bounded here
  // generously (kJitterS of mission time is 100 ms of wall time at warp 20).
  constexpr double kJitterS = 2.0;
  const double expected_s = CleanDeliveryS(up.size());
  const auto stats = relay.StatsJson();
  const auto& up_stats = stats["subsea_to_topside"];
  EXPECT_NEAR(up_stats["max_latency_s"].get<double>(), expected_s, kModelToleranceS);
  EXPECT_NEAR(up_stats["medium"]["latency_p50_s"].get<double>(), expected_s, kModelToleranceS);
  ASSERT_EQ(topside_times.size(), 1u);
  EXPECT_GE((topside_times[0] - sent).count(), expected_s - 1e-3);
  EXPECT_LE((topside_times[0] - sent).count(), expected_s + kJitterS);

  // Every key of the frame channel is still there, plus the medium's.
  for (const char* key : {"bitrate_bps", "delay_s", "mission_time_s", "subsea_connections",
                          "topside_connections", "modem"}) {
    EXPECT_TRUE(stats.contains(key)) << key;
  }
  EXPECT_DOUBLE_EQ(stats["bitrate_bps"].get<double>(), 5400.0);
  for (const char* key : {"frames_offered", "bytes_offered", "frames_delivered", "bytes_delivered",
                          "frames_dropped", "frames_bad", "busy_s", "max_latency_s"}) {
    EXPECT_TRUE(up_stats.contains(key)) << key;
  }
  EXPECT_EQ(up_stats["bytes_delivered"], up.size() + kFrameHeaderBytes);
  EXPECT_EQ(stats["topside_to_subsea"]["frames_delivered"], 1);
  for (const char* key : {"packets_offered", "packets_on_air", "packets_lost", "packets_corrupted",
                          "packets_duplicated", "utilisation", "queueing_delay_mean_s",
                          "latency_p95_s", "latency_max_s"}) {
    EXPECT_TRUE(up_stats["medium"].contains(key)) << key;
  }
  EXPECT_EQ(up_stats["medium"]["packets_on_air"], 1);
  EXPECT_GT(up_stats["medium"]["utilisation"].get<double>(), 0.0);
}

TEST_F(ModemRelayTest, TotalLossDeliversNothingAndTheRelayKeepsRunning) {
  config::LinkSimConfig c = ModemConfigFor("clean-5400");
  c.mutable_impairments()->set_loss_probability(1.0);
  Relay relay(io_, clock_, c);
  ASSERT_OK(relay.Start());
  std::vector<std::string> at_subsea, at_topside;
  auto subsea = Connect(relay.subsea_port(), &at_subsea);
  auto topside = Connect(relay.topside_port(), &at_topside);
  RunUntil([&] { return relay.StatsJson()["topside_connections"] == 1; });
  auto lost = [&] {
    return relay.StatsJson()["subsea_to_topside"]["medium"]["packets_lost"].get<int>();
  };
  for (int i = 0; i < 3; ++i) Send(*subsea, "mosaic " + std::to_string(i));
  RunUntil([&] { return lost() == 3; });
  EXPECT_EQ(lost(), 3);
  // Still relaying: the vehicle restarted (its connection closed) is accepted again and its
  // frames are carried (and lost).
  subsea->Close();
  RunUntil([&] { return relay.StatsJson()["subsea_connected"] == false; });
  std::vector<std::string> at_subsea2;
  auto subsea2 = Connect(relay.subsea_port(), &at_subsea2);
  RunUntil([&] { return relay.StatsJson()["subsea_connections"] == 2; });
  Send(*subsea2, "after reconnect");
  RunUntil([&] { return lost() == 4; });
  EXPECT_EQ(lost(), 4);
  io_.run_for(std::chrono::milliseconds(50));  // Nothing is on its way.
  EXPECT_TRUE(at_topside.empty());
  const auto stats = relay.StatsJson();
  EXPECT_EQ(stats["subsea_to_topside"]["frames_offered"], 4);
  EXPECT_EQ(stats["subsea_to_topside"]["frames_delivered"], 0);
  EXPECT_EQ(stats["subsea_to_topside"]["medium"]["packets_delivered"], 0);
}

TEST_F(ModemRelayTest, CorruptionShowsAsBadFramesAtTheReceiverThatRecovers) {
  config::LinkSimConfig c = ModemConfigFor("clean-5400");
  c.mutable_impairments()->set_corruption_probability(0.3);
  c.set_seed(3);
  const WarpedClock fast(500.0);  // No timing asserted here.
  Relay relay(io_, fast, c);
  ASSERT_OK(relay.Start());
  std::vector<std::string> at_subsea, at_topside;
  auto subsea = Connect(relay.subsea_port(), &at_subsea);
  auto topside = Connect(relay.topside_port(), &at_topside);
  RunUntil([&] { return relay.StatsJson()["topside_connections"] == 1; });
  constexpr int kFrames = 30;
  const std::string filler(80, '.');
  for (int i = 0; i < kFrames; ++i) Send(*subsea, "frame " + std::to_string(i) + filler);
  auto settled = [&] {
    const auto d = relay.StatsJson()["subsea_to_topside"];
    return d["frames_delivered"].get<int>() + d["frames_bad"].get<int>() >= kFrames ||
           d["medium"]["packets_delivered"].get<int>() >= kFrames;
  };
  RunUntil(settled);
  RunUntil([&] {
    return static_cast<int>(at_topside.size()) ==
           relay.StatsJson()["subsea_to_topside"]["frames_delivered"].get<int>();
  });
  const auto up = relay.StatsJson()["subsea_to_topside"];
  ASSERT_GT(up["medium"]["packets_corrupted"].get<int>(), 0);
  EXPECT_GE(up["frames_bad"].get<int>(), 1);
  EXPECT_EQ(up["frames_delivered"].get<int>(),
            kFrames - up["medium"]["packets_corrupted"].get<int>());
  ASSERT_FALSE(at_topside.empty());
  for (const std::string& f : at_topside) {
    EXPECT_EQ(f, "frame " + std::to_string(std::stoi(f.substr(6))) + filler);
  }
  // A later frame than the first bad one got through.
  int first_missing = 0;
  while (first_missing < static_cast<int>(at_topside.size()) &&
         at_topside[static_cast<size_t>(first_missing)] ==
             "frame " + std::to_string(first_missing) + filler)
    ++first_missing;
  EXPECT_GT(std::stoi(at_topside.back().substr(6)), first_missing);
}

// A client of the daemon <-> modem protocol: it records the control messages and the modem
// packets the relay sends it.
struct ProtocolClient {
  std::vector<wire::ModemControl> controls;
  std::vector<std::vector<uint8_t>> packets;
  std::shared_ptr<FramedConnection> conn;
  uint32_t grants() const {
    uint32_t n = 0;
    for (const auto& c : controls) n += c.grant_packets();
    return n;
  }
  void SendControl(const wire::ModemControl& c) {
    const std::string b = c.SerializeAsString();
    conn->Send(std::span(reinterpret_cast<const uint8_t*>(b.data()), b.size()), kFrameModemControl);
  }
};

std::unique_ptr<ProtocolClient> ConnectProtocol(asio::io_context& io, unsigned port) {
  auto client = std::make_unique<ProtocolClient>();
  tcp::socket s(io);
  s.connect({asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
  client->conn = FramedConnection::Create(std::move(s), 1 << 20);
  ProtocolClient* c = client.get();
  client->conn->Start({nullptr, nullptr, nullptr, [c](uint8_t flags, std::vector<uint8_t> p) {
                         if (flags == kFrameModemPacket) {
                           c->packets.push_back(std::move(p));
                         } else if (flags == kFrameModemControl) {
                           wire::ModemControl m;
                           EXPECT_TRUE(m.ParseFromArray(p.data(), static_cast<int>(p.size())));
                           c->controls.push_back(m);
                         }
                       }});
  return client;
}

TEST_F(ModemRelayTest, SaysHelloGrantsOneSlotAtATimeAndCarriesPacketsAsTheyAre) {
  Relay relay(io_, clock_, ModemConfigFor("clean-5400"));
  ASSERT_OK(relay.Start());
  auto subsea = ConnectProtocol(io_, relay.subsea_port());
  auto topside = ConnectProtocol(io_, relay.topside_port());
  RunUntil([&] { return subsea->grants() == 1 && topside->grants() == 1; });
  ASSERT_FALSE(subsea->controls.empty());
  const auto& hello = subsea->controls.front().hello();
  EXPECT_EQ(hello.mode(), "packets");
  EXPECT_EQ(hello.packet_bytes(), 2048u);
  EXPECT_EQ(hello.preset(), "clean-5400");
  EXPECT_FALSE(hello.full_duplex());
  // The first packet goes on air at once, so the next slot is granted at once; the relay
  // grants no further slot while a packet waits in its queue.
  const std::vector<uint8_t> p1(2048, 1), p2(100, 2);
  subsea->conn->Send(p1, kFrameModemPacket);
  RunUntil([&] { return subsea->grants() == 2; });
  EXPECT_EQ(subsea->grants(), 2u);
  subsea->conn->Send(p2, kFrameModemPacket);
  RunUntil([&] { return topside->packets.size() == 2; });
  ASSERT_EQ(topside->packets.size(), 2u);
  EXPECT_EQ(topside->packets[0], p1);  // As they were sent: no frame header, no re-slicing.
  EXPECT_EQ(topside->packets[1], p2);
  // A packet larger than the modem's is refused and counted, and the link goes on.
  subsea->conn->Send(std::vector<uint8_t>(3000, 3), kFrameModemPacket);
  RunUntil([&] { return relay.StatsJson()["modem"]["subsea_packets_refused"] == 1; });
  EXPECT_EQ(relay.StatsJson()["modem"]["subsea_packets_refused"], 1);
}

TEST_F(ModemRelayTest, TheRangeFollowsTheReportedPositionsWithLiveDistance) {
  config::LinkSimConfig c = ModemConfigFor("clean-5400");
  c.set_live_distance(true);
  Relay relay(io_, clock_, c);
  ASSERT_OK(relay.Start());
  auto subsea = ConnectProtocol(io_, relay.subsea_port());
  auto topside = ConnectProtocol(io_, relay.topside_port());
  RunUntil([&] { return subsea->grants() == 1 && topside->grants() == 1; });
  wire::ModemControl at;
  at.mutable_position()->set_x_m(300);
  at.mutable_position()->set_y_m(400);
  at.mutable_position()->set_depth_m(0);
  subsea->SendControl(at);
  RunFor(200);  // One position alone changes nothing.
  EXPECT_DOUBLE_EQ(relay.StatsJson()["modem"]["distance_m"].get<double>(), 1000.0);
  wire::ModemControl vessel;
  vessel.mutable_position()->set_x_m(0);
  vessel.mutable_position()->set_y_m(0);
  vessel.mutable_position()->set_depth_m(120);
  topside->SendControl(vessel);
  auto distance = [&] { return relay.StatsJson()["modem"]["distance_m"].get<double>(); };
  RunUntil([&] { return distance() != 1000.0; });
  EXPECT_NEAR(distance(), std::sqrt(300.0 * 300 + 400 * 400 + 120 * 120), 1e-9);
  EXPECT_NEAR(relay.StatsJson()["delay_s"].get<double>(), distance() / 1500.0, 1e-9);
  // Without --live-distance the same reports leave the range alone.
  Relay fixed(io_, clock_, ModemConfigFor("clean-5400"));
  ASSERT_OK(fixed.Start());
  auto s2 = ConnectProtocol(io_, fixed.subsea_port());
  auto t2 = ConnectProtocol(io_, fixed.topside_port());
  RunUntil([&] { return s2->grants() == 1 && t2->grants() == 1; });
  s2->SendControl(at);
  t2->SendControl(vessel);
  RunFor(200);
  EXPECT_DOUBLE_EQ(fixed.StatsJson()["modem"]["distance_m"].get<double>(), 1000.0);
}

TEST(LinkSimConfig, WithoutAModemTheStatisticsAreTheFrameChannels) {
  asio::io_context io;
  WarpedClock clock(1.0);
  config::LinkSimConfig c;
  c.set_subsea_port(0);
  c.set_topside_port(0);
  Relay relay(io, clock, c);
  const auto stats = relay.StatsJson();
  EXPECT_FALSE(stats.contains("modem"));
  EXPECT_FALSE(stats["subsea_to_topside"].contains("medium"));
}

}  // namespace
}  // namespace fls::link_sim
