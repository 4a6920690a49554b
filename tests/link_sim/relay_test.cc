// The relay over real sockets on loopback, with the io_context run on the test thread.
#include "fls/link_sim/relay.h"

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>

#include <sstream>

#include "fls/common/asio.h"
#include "fls/common/clock.h"
#include "fls/common/framed_connection.h"
#include "fls/common/framing.h"
#include "fls/common/log.h"
#include "fls/link_sim/link_sim_app.h"
#include "fls/testing/test_support.h"

namespace fls::link_sim {
namespace {

namespace asio = boost::asio;
using asio::ip::tcp;

config::LinkSimConfig FastLink() {
  config::LinkSimConfig c;
  c.set_subsea_port(0);
  c.set_topside_port(0);
  c.set_bitrate_bps(1e7);
  c.set_delay_ms(0);
  return c;
}

class RelayTest : public ::testing::Test {
 protected:
  std::shared_ptr<FramedConnection> Connect(unsigned port, std::vector<std::string>* received) {
    tcp::socket s(io_);
    s.connect({asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)});
    auto conn = FramedConnection::Create(std::move(s), 1 << 20);
    conn->Start({[received](std::vector<uint8_t> p) { received->emplace_back(p.begin(), p.end()); },
                 nullptr, nullptr});
    return conn;
  }
  // Runs the loop until `done` or a bounded number of handler rounds.
  void RunUntil(const std::function<bool()>& done) {
    for (int i = 0; i < 2000 && !done(); ++i) {
      io_.run_for(std::chrono::milliseconds(5));
      io_.restart();
    }
  }
  asio::io_context io_;
  WarpedClock clock_{1000.0};
};

TEST_F(RelayTest, CarriesFramesBothWays) {
  Relay relay(io_, clock_, FastLink());
  ASSERT_OK(relay.Start());
  std::vector<std::string> at_subsea, at_topside;
  auto subsea = Connect(relay.subsea_port(), &at_subsea);
  auto topside = Connect(relay.topside_port(), &at_topside);
  RunUntil([&] { return relay.StatsJson()["topside_connections"] == 1; });
  const std::string up = "partial mosaic", down = "go back";
  subsea->Send(std::span(reinterpret_cast<const uint8_t*>(up.data()), up.size()));
  topside->Send(std::span(reinterpret_cast<const uint8_t*>(down.data()), down.size()));
  RunUntil([&] { return !at_subsea.empty() && !at_topside.empty(); });
  ASSERT_EQ(at_topside.size(), 1u);
  EXPECT_EQ(at_topside[0], up);
  ASSERT_EQ(at_subsea.size(), 1u);
  EXPECT_EQ(at_subsea[0], down);
  const auto stats = relay.StatsJson();
  EXPECT_EQ(stats["subsea_to_topside"]["bytes_delivered"], up.size() + kFrameHeaderBytes);
  EXPECT_EQ(stats["topside_to_subsea"]["frames_delivered"], 1);
}

TEST_F(RelayTest, GarbageIsCountedAndTheLinkKeepsWorking) {
  Relay relay(io_, clock_, FastLink());
  ASSERT_OK(relay.Start());
  std::vector<std::string> at_subsea, at_topside;
  auto topside = Connect(relay.topside_port(), &at_topside);
  tcp::socket raw(io_);
  raw.connect(
      {asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(relay.subsea_port())});
  std::vector<uint8_t> bytes(3000, 0x5A);
  bytes[100] = 'F';
  bytes[101] = 'L';
  const auto good = EncodeFrame(std::vector<uint8_t>{'o', 'k'});
  bytes.insert(bytes.end(), good.begin(), good.end());
  asio::write(raw, asio::buffer(bytes));
  RunUntil([&] { return !at_topside.empty(); });
  ASSERT_EQ(at_topside.size(), 1u);
  EXPECT_EQ(at_topside[0], "ok");
  EXPECT_GE(relay.StatsJson()["subsea_to_topside"]["frames_bad"].get<int>(), 1);
}

TEST_F(RelayTest, HoldsFramesForASideThatIsNotConnectedYet) {
  Relay relay(io_, clock_, FastLink());
  ASSERT_OK(relay.Start());
  std::vector<std::string> at_subsea, at_topside;
  auto subsea = Connect(relay.subsea_port(), &at_subsea);
  const std::string up = "early";
  RunUntil([&] { return relay.StatsJson()["subsea_connections"] == 1; });
  subsea->Send(std::span(reinterpret_cast<const uint8_t*>(up.data()), up.size()));
  RunUntil([&] { return relay.StatsJson()["subsea_to_topside"]["frames_delivered"] == 1; });
  auto topside = Connect(relay.topside_port(), &at_topside);
  RunUntil([&] { return !at_topside.empty(); });
  ASSERT_EQ(at_topside.size(), 1u);
  EXPECT_EQ(at_topside[0], up);
}

TEST_F(RelayTest, APortInUseIsAnErrorNamingIt) {
  Relay first(io_, clock_, FastLink());
  ASSERT_OK(first.Start());
  config::LinkSimConfig c = FastLink();
  c.set_subsea_port(first.subsea_port());
  Relay second(io_, clock_, c);
  const Status s = second.Start();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find(std::to_string(first.subsea_port())), std::string::npos)
      << s.message();
}

// The relay's log lines while it lives, for counting them.
class LogCapture {
 public:
  LogCapture() : previous_(spdlog::default_logger()) {
    auto sink = std::make_shared<spdlog::sinks::ostream_sink_st>(out_);
    spdlog::set_default_logger(std::make_shared<spdlog::logger>("capture", sink));
  }
  ~LogCapture() { spdlog::set_default_logger(previous_); }
  LogCapture(const LogCapture&) = delete;
  LogCapture& operator=(const LogCapture&) = delete;
  std::string text() const { return out_.str(); }
  size_t Count(const std::string& what) const {
    const std::string t = out_.str();
    size_t n = 0;
    for (size_t at = t.find(what); at != std::string::npos; at = t.find(what, at + 1)) ++n;
    return n;
  }

 private:
  std::ostringstream out_;
  std::shared_ptr<spdlog::logger> previous_;
};

// The relay with a clock the test moves: connections' ages and the log's rate limit are
// mission time, so a test steps over the idle timeout instead of waiting for it.
class RelayConnectionsTest : public RelayTest {
 protected:
  void RunUntilManual(const std::function<bool()>& done) {
    for (int i = 0; i < 2000 && !done(); ++i) {
      manual_.Advance(Seconds(1e-3));  // Frame delivery on the fast link needs microseconds.
      io_.run_for(std::chrono::milliseconds(2));
      io_.restart();
    }
  }
  static void SendText(FramedConnection& c, const std::string& text) {
    c.Send(std::span(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
  }
  ManualClock manual_;
};

TEST_F(RelayConnectionsTest, KeepsAConnectionThatCarriedTrafficAndRefusesANewcomer) {
  Relay relay(io_, manual_, FastLink());
  ASSERT_OK(relay.Start());
  std::vector<std::string> at_subsea, at_topside, at_intruder;
  auto topside = Connect(relay.topside_port(), &at_topside);
  auto subsea = Connect(relay.subsea_port(), &at_subsea);
  RunUntilManual([&] { return relay.StatsJson()["subsea_connections"] == 1; });
  SendText(*subsea, "first");
  RunUntilManual([&] { return at_topside.size() == 1; });
  auto intruder = Connect(relay.subsea_port(), &at_intruder);
  RunUntilManual([&] { return relay.StatsJson()["subsea_connections_refused"] == 1; });
  RunUntilManual([&] { return !intruder->open(); });
  EXPECT_FALSE(intruder->open()) << "the newcomer was not closed";
  // The daemon still holds the port, both ways.
  SendText(*subsea, "second");
  SendText(*topside, "down");
  RunUntilManual([&] { return at_topside.size() == 2 && at_subsea.size() == 1; });
  ASSERT_EQ(at_topside.size(), 2u);
  EXPECT_EQ(at_topside[1], "second");
  ASSERT_EQ(at_subsea.size(), 1u);
  const auto stats = relay.StatsJson();
  EXPECT_EQ(stats["subsea_connections"], 1);
  EXPECT_EQ(stats["subsea_connections_replaced"], 0);
}

TEST_F(RelayConnectionsTest, ANewcomerReplacesAConnectionThatCarriedNothing) {
  Relay relay(io_, manual_, FastLink());
  ASSERT_OK(relay.Start());
  std::vector<std::string> at_old, at_new, at_topside;
  auto topside = Connect(relay.topside_port(), &at_topside);
  auto silent = Connect(relay.subsea_port(), &at_old);
  RunUntilManual([&] { return relay.StatsJson()["subsea_connections"] == 1; });
  auto daemon = Connect(relay.subsea_port(), &at_new);
  RunUntilManual([&] { return relay.StatsJson()["subsea_connections"] == 2; });
  SendText(*daemon, "restarted");
  RunUntilManual([&] { return at_topside.size() == 1; });
  ASSERT_EQ(at_topside.size(), 1u);
  EXPECT_EQ(at_topside[0], "restarted");
  EXPECT_EQ(relay.StatsJson()["subsea_connections_replaced"], 1);
  EXPECT_EQ(relay.StatsJson()["subsea_connections_refused"], 0);
}

TEST_F(RelayConnectionsTest, ANewcomerReplacesAConnectionSilentPastTheIdleTimeout) {
  config::LinkSimConfig c = FastLink();
  c.set_displace_after_idle_s(30.0);
  Relay relay(io_, manual_, c);
  ASSERT_OK(relay.Start());
  std::vector<std::string> at_old, at_new, at_topside;
  auto topside = Connect(relay.topside_port(), &at_topside);
  auto hung = Connect(relay.subsea_port(), &at_old);
  RunUntilManual([&] { return relay.StatsJson()["subsea_connections"] == 1; });
  SendText(*hung, "then silence");
  RunUntilManual([&] { return at_topside.size() == 1; });
  // Within the timeout a newcomer is refused...
  manual_.Advance(Seconds(29.0));
  auto early = Connect(relay.subsea_port(), &at_new);
  RunUntilManual([&] { return relay.StatsJson()["subsea_connections_refused"] == 1; });
  // ...past it, the silent one is taken for dead and replaced.
  manual_.Advance(Seconds(2.0));
  auto daemon = Connect(relay.subsea_port(), &at_new);
  RunUntilManual([&] { return relay.StatsJson()["subsea_connections_replaced"] == 1; });
  EXPECT_EQ(relay.StatsJson()["subsea_connections_replaced"], 1);
  SendText(*daemon, "back");
  RunUntilManual([&] { return at_topside.size() == 2; });
  ASSERT_EQ(at_topside.size(), 2u);
  EXPECT_EQ(at_topside[1], "back");
}

TEST_F(RelayConnectionsTest, BadFramesAreCountedEachButLoggedAtMostOncePerInterval) {
  LogCapture log;
  config::LinkSimConfig c = FastLink();
  c.set_log_interval_s(10.0);
  Relay relay(io_, manual_, c);
  ASSERT_OK(relay.Start());
  tcp::socket raw(io_);
  raw.connect(
      {asio::ip::make_address("127.0.0.1"), static_cast<unsigned short>(relay.subsea_port())});
  // Frames whose payload fails its checksum: each one refused, then the next one read.
  std::vector<uint8_t> bad = EncodeFrame(std::vector<uint8_t>(40, 0x11));
  bad.back() ^= 0x01;
  std::vector<uint8_t> bytes;
  constexpr int kBad = 500;
  for (int i = 0; i < kBad; ++i) bytes.insert(bytes.end(), bad.begin(), bad.end());
  asio::write(raw, asio::buffer(bytes));
  auto bad_frames = [&] { return relay.StatsJson()["subsea_to_topside"]["frames_bad"].get<int>(); };
  // The clock stands still meanwhile, so all of them fall in one interval.
  for (int i = 0; i < 2000 && bad_frames() < kBad; ++i) {
    io_.run_for(std::chrono::milliseconds(2));
    io_.restart();
  }
  ASSERT_EQ(bad_frames(), kBad);
  EXPECT_EQ(log.Count("refused a frame"), 1u) << log.text();
  // The next interval's first one says how many were not logged.
  manual_.Advance(Seconds(10.0));
  asio::write(raw, asio::buffer(bad));
  for (int i = 0; i < 2000 && bad_frames() < kBad + 1; ++i) {
    io_.run_for(std::chrono::milliseconds(2));
    io_.restart();
  }
  EXPECT_EQ(log.Count("refused a frame"), 2u) << log.text();
  EXPECT_NE(log.text().find("(499 more like it not logged)"), std::string::npos) << log.text();
  EXPECT_EQ(relay.StatsJson()["log_lines_suppressed"], kBad - 1);
}

TEST(LogLimiter, LogsTheFirstThenOnePerIntervalWithTheCountSuppressed) {
  LogLimiter limiter(10.0);
  uint64_t suppressed = 99;
  EXPECT_TRUE(limiter.Allow(0.0, &suppressed));
  EXPECT_EQ(suppressed, 0u);
  EXPECT_FALSE(limiter.Allow(1.0, &suppressed));
  EXPECT_FALSE(limiter.Allow(9.9, &suppressed));
  EXPECT_TRUE(limiter.Allow(10.0, &suppressed));
  EXPECT_EQ(suppressed, 2u);
  EXPECT_TRUE(limiter.Allow(100.0, &suppressed));
  EXPECT_EQ(suppressed, 0u);
  EXPECT_EQ(limiter.events(), 5u);
  EXPECT_EQ(limiter.suppressed_total(), 2u);
}

TEST(LinkSimConfig, ValidationNamesTheField) {
  config::LinkSimConfig c;
  c.set_bitrate_bps(0);
  EXPECT_NE(ValidateConfig(c).message().find("bitrate_bps"), std::string::npos);
  c = {};
  c.set_delay_ms(-3);
  EXPECT_NE(ValidateConfig(c).message().find("delay_ms"), std::string::npos);
  c = {};
  c.set_subsea_port(5000);
  c.set_topside_port(5000);
  EXPECT_FALSE(ValidateConfig(c).ok());
  EXPECT_OK(ValidateConfig(config::LinkSimConfig()));
}

TEST(LinkSimConfig, DelayComesFromDistanceUnlessGiven) {
  config::LinkSimConfig c;
  c.set_distance_m(3000);
  EXPECT_DOUBLE_EQ(OneWayDelay(c).count(), 2.0);
  c.set_delay_ms(250);
  EXPECT_DOUBLE_EQ(OneWayDelay(c).count(), 0.25);
}

}  // namespace
}  // namespace fls::link_sim

namespace fls::link_sim {
namespace {

TEST(LiveStatsLine, ShowsEachDirectionsTrafficShareOnAirAndModemLosses) {
  const nlohmann::json stats = {{"mission_time_s", 100.0},
                                {"subsea_to_topside",
                                 {{"frames_delivered", 12},
                                  {"bytes_delivered", 45300},
                                  {"busy_s", 10.0},
                                  {"frames_dropped", 1},
                                  {"medium",
                                   {{"utilisation", 0.83},
                                    {"packets_lost", 2},
                                    {"packets_lost_outage", 1},
                                    {"latency_p95_s", 3.14}}}}},
                                {"topside_to_subsea",
                                 {{"frames_delivered", 3},
                                  {"bytes_delivered", 400},
                                  {"busy_s", 1.0},
                                  {"frames_dropped", 0}}}};
  EXPECT_EQ(LiveStatsLine(stats),
            "t 100.0 s | up: 12 frames 45.3 kB, on air 83 %, dropped 1, lost 3 pkts, p95 3.1 s | "
            "down: 3 frames 0.4 kB, on air 1 %, dropped 0");
}

}  // namespace
}  // namespace fls::link_sim
