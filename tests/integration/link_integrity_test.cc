// No silent loss on the link, with the real processes on loopback: a modem whose packets are
// too small for the tag is refused and what waits is reported undeliverable, not framed and
// forgotten; a partial mosaic the vehicle's link gives up at its TTL is reported to the station,
// which marks it lost and finishes; a process reconnecting to fls-link-sim's ports every 0.2 s
// displaces neither daemon.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "fls/common/asio.h"
#include "fls/common/link/key_store.h"
#include "fls/demo/child_process.h"
#include "fls/testing/test_support.h"

namespace fls {
namespace {

using std::chrono::milliseconds;

struct Mission {
  explicit Mission(std::string d) : dir(std::move(d)) {}
  std::string dir;
  std::optional<demo::ChildProcess> link, topside, subsea;
  unsigned subsea_port = 0, topside_port = 0;
};

// Starts fls-link-sim with `link_args` and reads its ports.
void StartLink(Mission* m, std::vector<std::string> link_args) {
  std::vector<std::string> args = {"--subsea-port", "0", "--topside-port", "0",
                                   "--live-stats",  "0", "--stats-json",   m->dir + "/link.json"};
  args.insert(args.end(), link_args.begin(), link_args.end());
  auto link = demo::ChildProcess::Start(test::BinDir() + "/fls-link-sim", args,
                                        m->dir + "/link.out", m->dir + "/link.log");
  ASSERT_TRUE(link.ok()) << link.status().ToString();
  m->link.emplace(std::move(*link));
  ASSERT_TRUE(
      demo::ReadLinkSimPorts(m->dir + "/link.out", *m->link, &m->subsea_port, &m->topside_port)
          .ok());
}

void StartTopside(Mission* m, std::vector<std::string> extra) {
  std::vector<std::string> args = {
      "--link",          "127.0.0.1:" + std::to_string(m->topside_port),
      "--out",           m->dir + "/out",
      "--warp",          "20",
      "--stats-json",    m->dir + "/topside.json",
      "--max-runtime-s", "3000"};
  args.insert(args.end(), extra.begin(), extra.end());
  auto p = demo::ChildProcess::Start(test::BinDir() + "/fls-topside", args, m->dir + "/topside.out",
                                     m->dir + "/topside.log");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  m->topside.emplace(std::move(*p));
}

void StartSubsea(Mission* m, std::vector<std::string> extra) {
  std::vector<std::string> args = {
      "--link",           "127.0.0.1:" + std::to_string(m->subsea_port),
      "--scenario",       "transect",
      "--cell-m",         "0.2",
      "--ping-rate-hz",   "10",
      "--send-threshold", "0",
      "--warp",           "20",
      "--stats-json",     m->dir + "/subsea.json",
      "--stats-every",    "2"};
  args.insert(args.end(), extra.begin(), extra.end());
  auto p = demo::ChildProcess::Start(test::BinDir() + "/fls-subsea", args, m->dir + "/subsea.out",
                                     m->dir + "/subsea.log");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  m->subsea.emplace(std::move(*p));
}

// Reads a JSON file a process rewrites as it goes until `done` holds for it, within `deadline`.
nlohmann::json WaitForJson(const std::string& path,
                           const std::function<bool(const nlohmann::json&)>& done,
                           std::chrono::seconds deadline) {
  const auto end = std::chrono::steady_clock::now() + deadline;
  nlohmann::json j;
  while (std::chrono::steady_clock::now() < end) {
    std::ifstream in(path);
    if (in) {
      j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
      if (!j.is_discarded() && done(j)) return j;
    }
    std::this_thread::sleep_for(milliseconds(100));  // Polling a file: no event to wait on.
  }
  return j;
}

size_t CountLines(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST(LinkIntegrity, AnFskModemTooSmallForTheFullTagIsRefusedAndTheMessagesReportedUndeliverable) {
  Mission m(test::TempDir("link_integrity_fsk"));
  const std::string key = m.dir + "/vehicle.key";
  ASSERT_TRUE(link::CreateKeyFile(key).ok());
  // The trial's case: 32-byte packets, the default 16-byte tag.
  ASSERT_NO_FATAL_FAILURE(StartLink(
      &m, {"--modem", "fsk-80bps", "--bitrate-bps", "54000", "--loss", "0.1", "--warp", "20"}));
  ASSERT_NO_FATAL_FAILURE(StartTopside(&m, {"--key-file", key}));
  ASSERT_NO_FATAL_FAILURE(StartSubsea(&m, {"--frames", "300", "--partial-every", "60", "--key-file",
                                           key, "--state-dir", m.dir + "/state"}));
  const nlohmann::json s = WaitForJson(
      m.dir + "/subsea.json",
      [](const nlohmann::json& j) {
        return j.value("mission_complete", false) && j["link"].value("hellos_refused", 0) >= 2 &&
               j["link"].value("messages_undeliverable", 0) > 0;
      },
      std::chrono::seconds(120));
  EXPECT_EQ(m.subsea->Stop(milliseconds(5000)), 0);
  EXPECT_EQ(m.topside->Stop(milliseconds(5000)), 0);
  m.link->Stop(milliseconds(3000));
  const nlohmann::json t = test::ReadJson(m.dir + "/topside.json");
  ASSERT_TRUE(s.contains("link")) << s.dump();
  // Held, and said so: nothing framed into the modem, every partial still waiting.
  EXPECT_GE(s["link"]["hellos_refused"].get<int>(), 2) << s.dump();
  EXPECT_EQ(s["link"]["messages_framed"], 0);
  EXPECT_EQ(s["link"]["mode"], "refused");
  EXPECT_GE(s["link"]["messages_undeliverable"].get<int>(), s["partial_mosaics_sent"].get<int>());
  EXPECT_NE(s["link"]["problem"].get<std::string>().find("32-byte"), std::string::npos);
  EXPECT_NE(s["link"]["problem"].get<std::string>().find("16-byte tags"), std::string::npos);
  // The vessel's end refuses it the same way.
  EXPECT_EQ(t["link"]["messages_framed"], 0);
  EXPECT_GE(t["link"]["hellos_refused"].get<int>(), 1);
  EXPECT_NE(t["link"]["problem"].get<std::string>().find("32-byte"), std::string::npos);
  // Logged, rate-limited: one line a minute of mission time however often it reconnects.
  const std::string log = test::ReadText(m.dir + "/subsea.log");
  EXPECT_GE(CountLines(log, "modem hello refused"), 1u);
  EXPECT_LT(CountLines(log, "modem hello refused"),
            static_cast<size_t>(s["link"]["hellos_refused"].get<int>()) + 1);
  EXPECT_EQ(log.find("sending whole frames"), std::string::npos);
}

TEST(LinkIntegrity, APartialGivenUpAtItsTtlIsReportedLostAndTheStationFinishes) {
  Mission m(test::TempDir("link_integrity_ttl"));
  // An outage long past the partials' TTL: those in it are given up; the statuses after it say
  // which.
  {
    std::ofstream(m.dir + "/link.pb.txt") << "impairments { outage { start_s: 20 end_s: 200 } }\n";
    std::ofstream(m.dir + "/subsea.pb.txt") << "link { partial_mosaic_ttl_s: 40 }\n";
  }
  ASSERT_NO_FATAL_FAILURE(
      StartLink(&m, {"--config", m.dir + "/link.pb.txt", "--modem", "clean-5400", "--warp", "20"}));
  ASSERT_NO_FATAL_FAILURE(StartTopside(&m, {"--exit-when-complete"}));
  ASSERT_NO_FATAL_FAILURE(StartSubsea(
      &m, {"--config", m.dir + "/subsea.pb.txt", "--frames", "1200", "--partial-every", "60"}));
  const auto code = m.topside->WaitFor(milliseconds(120000));
  ASSERT_TRUE(code.has_value()) << "fls-topside --exit-when-complete did not finish; see " << m.dir;
  EXPECT_EQ(*code, 0);
  EXPECT_EQ(m.subsea->Stop(milliseconds(5000)), 0);
  m.link->Stop(milliseconds(3000));
  const nlohmann::json t = test::ReadJson(m.dir + "/topside.json");
  const nlohmann::json s = test::ReadJson(m.dir + "/subsea.json");
  const int sent = s["partial_mosaics_sent"];
  const int lost = t["partial_mosaics_lost"];
  EXPECT_GE(lost, 1) << t.dump();
  EXPECT_EQ(t["partial_mosaics_received"].get<int>() + lost, sent);
  // A partial given up may still have arrived (its ACK lost in the outage): not lost then.
  EXPECT_LE(lost, s["partial_mosaics_given_up"].get<int>()) << s.dump();
  EXPECT_EQ(t["vehicle"]["partial_mosaics_given_up"], s["partial_mosaics_given_up"]);
  EXPECT_EQ(t["complete"], true);
  EXPECT_NE(test::ReadText(m.dir + "/topside.log").find("lost: the vehicle's link gave it up"),
            std::string::npos);
}

TEST(LinkIntegrity, AReconnectFloodOnBothPortsDisplacesNeitherDaemonAndEveryPartialArrives) {
  Mission m(test::TempDir("link_integrity_flood"));
  ASSERT_NO_FATAL_FAILURE(StartLink(&m, {"--modem", "clean-5400", "--warp", "20"}));
  ASSERT_NO_FATAL_FAILURE(StartTopside(&m, {"--exit-when-complete"}));
  ASSERT_NO_FATAL_FAILURE(StartSubsea(&m, {"--frames", "600", "--partial-every", "60"}));
  // Another local process: connects to each port every 0.2 s, holds a moment, goes.
  std::atomic<bool> stop{false};
  std::atomic<int> attempts{0};
  std::thread flood([&] {
    boost::asio::io_context io;
    const auto address = boost::asio::ip::make_address("127.0.0.1");
    for (int i = 0; i < 3000 && !stop; ++i) {
      for (unsigned port : {m.subsea_port, m.topside_port}) {
        boost::asio::ip::tcp::socket s(io);
        boost::system::error_code ec;
        s.connect({address, static_cast<unsigned short>(port)}, ec);
        if (!ec) ++attempts;
      }
      std::this_thread::sleep_for(milliseconds(200));  // The flood's own pace.
    }
  });
  const auto code = m.topside->WaitFor(milliseconds(120000));
  stop = true;
  flood.join();
  ASSERT_TRUE(code.has_value()) << "the mission did not complete under the flood; see " << m.dir;
  EXPECT_EQ(*code, 0);
  EXPECT_EQ(m.subsea->Stop(milliseconds(5000)), 0);
  m.link->Stop(milliseconds(3000));
  const nlohmann::json l = test::ReadJson(m.dir + "/link.json");
  const nlohmann::json t = test::ReadJson(m.dir + "/topside.json");
  const nlohmann::json s = test::ReadJson(m.dir + "/subsea.json");
  EXPECT_GE(attempts.load(), 10);
  EXPECT_GE(l["subsea_connections_refused"].get<int>(), 5) << l.dump();
  EXPECT_GE(l["topside_connections_refused"].get<int>(), 5) << l.dump();
  EXPECT_EQ(t["partial_mosaics_received"], s["partial_mosaics_sent"]);
  EXPECT_EQ(t["partial_mosaics_lost"], 0);
  EXPECT_EQ(s["link"]["messages_expired"], 0);
  // Each refused connection counted, the log rate-limited.
  const std::string log = test::ReadText(m.dir + "/link.log");
  EXPECT_LT(CountLines(log, "refused a connection"),
            static_cast<size_t>(l["subsea_connections_refused"].get<int>() +
                                l["topside_connections_refused"].get<int>()));
}

TEST(LinkIntegrity, ABadTagLengthIsAConfigErrorExitingTwoInBothDaemons) {
  const std::string dir = test::TempDir("link_integrity_tag_bytes");
  for (const std::string daemon : {"fls-subsea", "fls-topside"}) {
    std::vector<std::string> args = {"--link", "127.0.0.1:1", "--tag-bytes", "3"};
    if (daemon == "fls-topside") args.insert(args.end(), {"--out", dir + "/out"});
    auto p = demo::ChildProcess::Start(test::BinDir() + "/" + daemon, args,
                                       dir + "/" + daemon + ".out", dir + "/" + daemon + ".err");
    ASSERT_TRUE(p.ok());
    EXPECT_EQ(p->WaitFor(milliseconds(10000)), 2) << daemon;
    const std::string err = test::ReadText(dir + "/" + daemon + ".err");
    EXPECT_NE(err.find("link.tag_bytes 3"), std::string::npos) << daemon << ": " << err;
  }
}

TEST(LinkIntegrity, AnAllZeroKeyIsRefusedByFlsKeyAndByTheDaemons) {
  const std::string dir = test::TempDir("link_integrity_zero_key");
  const std::string key = dir + "/zero.key";
  { std::ofstream(key) << std::string(64, '0') << "\n"; }
  ASSERT_EQ(::chmod(key.c_str(), 0600), 0);
  auto check = demo::ChildProcess::Start(test::BinDir() + "/fls-key", {"check", key},
                                         dir + "/check.out", dir + "/check.err");
  ASSERT_TRUE(check.ok());
  EXPECT_EQ(check->WaitFor(milliseconds(10000)), 1);
  EXPECT_NE(test::ReadText(dir + "/check.err").find("not a secret"), std::string::npos);
  EXPECT_EQ(test::ReadText(dir + "/check.out").find("fingerprint"), std::string::npos);
  auto subsea = demo::ChildProcess::Start(
      test::BinDir() + "/fls-subsea",
      {"--link", "127.0.0.1:1", "--key-file", key, "--state-dir", dir + "/state"},
      dir + "/subsea.out", dir + "/subsea.err");
  ASSERT_TRUE(subsea.ok());
  EXPECT_EQ(subsea->WaitFor(milliseconds(10000)), 1);
  const std::string err = test::ReadText(dir + "/subsea.err");
  EXPECT_NE(err.find(key), std::string::npos) << err;
  EXPECT_NE(err.find("fls-key generate"), std::string::npos) << err;
}

}  // namespace
}  // namespace fls
