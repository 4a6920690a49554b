// fls-bench link: the transport over the simulated acoustic medium (virtual time, the same
// Medium fls-link-sim runs), and fls-link-sim itself as a process on loopback (its throttle's
// fidelity and its relay's ceiling).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <thread>
#include <vector>

#include "fls/bench/suites.h"
#include "fls/common/asio.h"
#include "fls/common/framing.h"
#include "fls/common/link/arq.h"
#include "fls/demo/child_process.h"
#include "fls/link_sim/medium.h"
#include "fls/link_sim/transport_run.h"

namespace fls::bench {
namespace {

using link_sim::End;
using link_sim::Medium;
using link_sim::Percentile;
using link_sim::TransportMessage;

struct CaseResult {
  uint64_t sent = 0, delivered = 0, duplicates = 0, expired = 0;
  uint64_t app_bytes = 0;
  double elapsed_s = 0;
  std::vector<double> command_latency_s;
  std::vector<double> status_latency_s;
};

std::vector<uint8_t> RandomBytes(size_t n, std::mt19937& rng) {
  std::vector<uint8_t> v(n);
  for (auto& b : v) b = static_cast<uint8_t>(rng());
  return v;
}

// ---------------------------------------------------------------------------------------------
// fls-link-sim as a process.

using boost::asio::ip::tcp;

struct RelayRun {
  double configured_bps = 0;
  double measured_bps = 0;  // Frame bytes (header included) over the arrival span.
  uint64_t frames = 0, bytes = 0;
  double seconds = 0;
};

// Starts fls-link-sim at `bitrate_bps` with no delay, sends `frames` frames of `payload_bytes`
// from its subsea side, at most `window` ahead of what the topside side has received, and times
// their arrival at the topside side.
Result<RelayRun> TimeRelay(const std::string& bin_dir, const std::string& work_dir,
                           double bitrate_bps, size_t payload_bytes, int frames, int window) {
  const std::string out_path = work_dir + "/fls-link-sim.out";
  auto child = demo::ChildProcess::Start(
      bin_dir + "/fls-link-sim",
      {"--subsea-port", "0", "--topside-port", "0", "--bitrate-bps", std::to_string(bitrate_bps),
       "--delay-ms", "0", "--log-level", "warn"},
      out_path, work_dir + "/fls-link-sim.log");
  if (!child.ok()) return child.status();
  unsigned subsea_port = 0, topside_port = 0;
  if (Status s = demo::ReadLinkSimPorts(out_path, *child, &subsea_port, &topside_port); !s.ok()) {
    return s;
  }
  boost::asio::io_context io;
  tcp::socket up(io), down(io);
  boost::system::error_code ec;
  up.connect({boost::asio::ip::make_address("127.0.0.1"), static_cast<uint16_t>(subsea_port)}, ec);
  if (!ec) {
    down.connect({boost::asio::ip::make_address("127.0.0.1"), static_cast<uint16_t>(topside_port)},
                 ec);
  }
  if (ec) return Status::Unavailable("cannot connect to fls-link-sim: " + ec.message());
  up.set_option(tcp::no_delay(true));
  std::atomic<int> received{0};
  std::atomic<bool> failed{false};
  std::thread writer([&] {
    std::mt19937 rng(7);
    const std::vector<uint8_t> frame = EncodeFrame(RandomBytes(payload_bytes, rng));
    for (int i = 0; i < frames && !failed; ++i) {
      while (i - received.load() >= window && !failed) std::this_thread::yield();
      boost::system::error_code wec;
      boost::asio::write(up, boost::asio::buffer(frame), wec);
      if (wec) failed = true;
    }
  });
  std::vector<uint8_t> buffer;
  std::vector<uint8_t> chunk(1 << 16);
  std::chrono::steady_clock::time_point first{}, last{};
  const auto deadline =
      std::chrono::steady_clock::now() +
      std::chrono::seconds(30 +
                           static_cast<int>(8.0 * frames * (payload_bytes + 16) / bitrate_bps));
  RelayRun run;
  run.configured_bps = bitrate_bps;
  while (received < frames && !failed && std::chrono::steady_clock::now() < deadline) {
    const size_t n = down.read_some(boost::asio::buffer(chunk), ec);
    if (ec) {
      failed = true;
      break;
    }
    buffer.insert(buffer.end(), chunk.begin(), chunk.begin() + static_cast<long>(n));
    size_t used = 0;
    for (;;) {
      const FrameDecode d = DecodeFrame(std::span(buffer).subspan(used), payload_bytes + 16);
      if (d.kind == FrameDecode::Kind::kNeedMore) break;
      used += d.consumed;
      if (d.kind != FrameDecode::Kind::kFrame) continue;
      const auto t = std::chrono::steady_clock::now();
      if (received == 0) first = t;
      last = t;
      ++received;
    }
    buffer.erase(buffer.begin(), buffer.begin() + static_cast<long>(used));
  }
  failed = failed || received < frames;
  writer.join();
  child->Stop(std::chrono::milliseconds(2000));
  if (failed) {
    return Status::Unavailable("fls-link-sim delivered " + std::to_string(received.load()) +
                               " of " + std::to_string(frames) + " frames");
  }
  run.frames = static_cast<uint64_t>(frames);
  run.bytes = run.frames * (payload_bytes + kFrameHeaderBytes);
  run.seconds = std::chrono::duration<double>(last - first).count();
  // The first frame's arrival starts the clock: the span covers the other frames' air time.
  run.measured_bps =
      run.seconds > 0
          ? 8.0 * static_cast<double>(run.bytes - (payload_bytes + kFrameHeaderBytes)) / run.seconds
          : 0.0;
  return run;
}

}  // namespace

Result<nlohmann::json> RunLinkBench(const LinkBenchOptions& o) {
  nlohmann::json out = {{"cases", nlohmann::json::array()}};
  auto preset = link_sim::ModemPreset("clean-5400");
  if (!preset.ok()) return preset.status();
  const link_sim::ModemConfig modem = *preset;  // 5,400 bps, 2,048 B, half duplex, 1,000 m.
  struct Case {
    const char* name;
    const char* loss_name;
    double loss_rate;  // The long-run fraction of packets lost.
    link_sim::LossModel loss;
    size_t fec_group = 0;  // Erasure coding (issue 6, item 10): 0 = ARQ alone.
  };
  // Gilbert-Elliott: bursts of 3 packets on average, 30 % of packets lost in the long run.
  const link_sim::GilbertElliottLoss burst{.p_good_to_bad = 0.3 / 0.7 / 3.0,
                                           .p_bad_to_good = 1.0 / 3.0,
                                           .loss_good = 0.0,
                                           .loss_bad = 1.0};
  const size_t g = o.fec_group;
  const Case cases[] = {
      {"clean", "none", 0.0, link_sim::NoLoss{}, 0},
      {"loss10", "iid", 0.10, link_sim::IidLoss{.loss_probability = 0.10}, 0},
      {"burst30", "gilbert-elliott", link_sim::StationaryLossRate(burst), burst, 0},
      // The same with a repair packet per fec_group mosaic fragments, and i.i.d. 30 % loss
      // both ways: does erasure coding beat ARQ alone at high loss?
      {"loss30", "iid", 0.30, link_sim::IidLoss{.loss_probability = 0.30}, 0},
      {"clean_fec", "none", 0.0, link_sim::NoLoss{}, g},
      {"loss10_fec", "iid", 0.10, link_sim::IidLoss{.loss_probability = 0.10}, g},
      {"burst30_fec", "gilbert-elliott", link_sim::StationaryLossRate(burst), burst, g},
      {"loss30_fec", "iid", 0.30, link_sim::IidLoss{.loss_probability = 0.30}, g},
  };
  std::printf(
      "link: %.0f bps, %zu B packets, %s duplex, %.0f m; %d mosaics of %zu B from the "
      "vehicle, a %zu B command every %.0f s from the vessel (and a %zu B status 5 s after each "
      "from the vehicle)\n",
      modem.bitrate_bps, modem.packet_bytes, modem.full_duplex ? "full" : "half", modem.distance_m,
      o.mosaics, o.mosaic_bytes, o.command_bytes, o.command_every_s, o.status_bytes);
  std::printf("  %-8s %-16s %5s %5s %9s %10s %8s %10s %10s %12s\n", "case", "loss model", "loss",
              "sent", "delivered", "duplicates", "expired", "efficiency", "cmd_p95_s",
              "status_p95_s");
  const double packet_s = link_sim::AirTime(modem, modem.packet_bytes).count();
  const double propagation_s = link_sim::PropagationDelay(modem, modem.distance_m).count();
  for (const Case& c : cases) {
    link_sim::ImpairmentConfig imp;
    imp.loss = c.loss;
    auto medium = Medium::Create(modem, imp, o.seed);
    if (!medium.ok()) return medium.status();
    std::mt19937 rng(static_cast<uint32_t>(o.seed));
    std::vector<TransportMessage> messages;
    for (int i = 0; i < o.mosaics; ++i) {
      messages.push_back({End::kSubsea, static_cast<uint64_t>(1 + i), 0.0, 1e6,
                          RandomBytes(o.mosaic_bytes, rng), link::kRankPartialMosaic});
    }
    // Commands while the mosaics are in transfer (the clean transfer's duration).
    const double transfer_s = 8.0 * o.mosaics * o.mosaic_bytes / modem.bitrate_bps;
    uint64_t id = 1000;
    for (double t = 10.0; t < transfer_s * 0.8; t += o.command_every_s) {
      messages.push_back(
          {End::kTopside, id, t, 600.0, RandomBytes(o.command_bytes, rng), link::kRankCommand});
      // The vehicle's status, from the same sender as the mosaics, outranking them.
      messages.push_back({End::kSubsea, 100000 + id++, t + 5.0, 600.0,
                          RandomBytes(o.status_bytes, rng), link::kRankStatus});
    }
    link_sim::TransportRunOptions run_options;
    run_options.fec_group = c.fec_group;
    const link_sim::TransportRunResult run = link_sim::RunTransport(*medium, messages, run_options);
    CaseResult r;
    r.sent = messages.size();
    r.duplicates = run.duplicates;
    r.app_bytes = run.app_bytes;
    r.elapsed_s = run.last_delivery_s - run.first_offer_s;
    for (size_t i = 0; i < messages.size(); ++i) {
      const link_sim::TransportOutcome& oc = run.outcomes[i];
      if (oc.delivered) ++r.delivered;
      if (oc.expired) ++r.expired;
      if (oc.delivered && messages[i].rank == link::kRankCommand) {
        r.command_latency_s.push_back(oc.delivered_s - messages[i].at_s);
      }
      if (oc.delivered && messages[i].rank == link::kRankStatus) {
        r.status_latency_s.push_back(oc.delivered_s - messages[i].at_s);
      }
    }
    const double efficiency =
        r.elapsed_s > 0 ? 8.0 * static_cast<double>(r.app_bytes) / (modem.bitrate_bps * r.elapsed_s)
                        : 0.0;
    const double p95 = Percentile(r.command_latency_s, 0.95);
    std::printf("  %-8s %-16s %5.2f %5llu %9llu %10llu %8llu %10.3f %10.2f %12.2f\n", c.name,
                c.loss_name, c.loss_rate, static_cast<unsigned long long>(r.sent),
                static_cast<unsigned long long>(r.delivered),
                static_cast<unsigned long long>(r.duplicates),
                static_cast<unsigned long long>(r.expired), efficiency, p95,
                Percentile(r.status_latency_s, 0.95));
    out["cases"].push_back({{"name", c.name},
                            {"bitrate_bps", modem.bitrate_bps},
                            {"distance_m", modem.distance_m},
                            {"duplex", modem.full_duplex ? "full" : "half"},
                            {"loss", c.loss_rate},
                            {"loss_model", c.loss_name},
                            {"packet_bytes", modem.packet_bytes},
                            {"sent", r.sent},
                            {"delivered", r.delivered},
                            {"duplicates", r.duplicates},
                            {"expired", r.expired},
                            {"elapsed_s", r.elapsed_s},
                            {"efficiency", efficiency},
                            {"commands", r.command_latency_s.size()},
                            {"command_latency_s_p50", Percentile(r.command_latency_s, 0.5)},
                            {"command_latency_s_p95", p95},
                            {"command_latency_s_max", Percentile(r.command_latency_s, 1.0)},
                            {"status_latency_s_p95", Percentile(r.status_latency_s, 0.95)},
                            {"fec_group", c.fec_group},
                            {"packets_on_air", run.packets_on_air},
                            {"repair_packets", run.repair_packets},
                            {"fragments_repaired", run.fragments_repaired},
                            {"fragments_retransmitted", run.fragments_retransmitted}});
  }
  // The seal's cost (issue 8, item 1): the same traffic plaintext, sealed with the full 16-byte
  // tag, and with an 8-byte tag, on a large-packet and two small-packet modems. Efficiency is
  // application bytes over the bits the modem could carry in the time taken.
  std::printf("  security: efficiency of the same traffic, plaintext and sealed\n");
  std::printf("  %-17s %7s %8s %10s %9s %12s\n", "modem", "packet", "tag_B", "efficiency",
              "vs_plain", "overhead_B");
  out["security"] = nlohmann::json::array();
  for (const char* preset_name : {"clean-5400", "micromodem-rate1", "fsk-80bps"}) {
    auto m = link_sim::ModemPreset(preset_name);
    if (!m.ok()) return m.status();
    // About 20 minutes of the modem's air time, in messages a few packets long (two on the
    // smallest packets, whose ACK bitmap holds only a few fragments a message).
    const size_t bytes = m->packet_bytes * (m->packet_bytes < 64 ? 2 : 6);
    const int count = std::max(3, static_cast<int>(1200.0 * m->bitrate_bps / 8.0 / bytes));
    std::mt19937 rng(static_cast<uint32_t>(o.seed));
    std::vector<TransportMessage> messages;
    for (int i = 0; i < count; ++i) {
      messages.push_back({End::kSubsea, static_cast<uint64_t>(1 + i), 0.0, 1e7,
                          RandomBytes(bytes, rng), link::kRankPartialMosaic});
    }
    double plain_efficiency = 0.0;
    for (size_t tag : {size_t{0}, size_t{16}, size_t{8}}) {
      auto medium = Medium::Create(*m, {}, o.seed);
      if (!medium.ok()) return medium.status();
      link_sim::TransportRunOptions ro;
      if (tag > 0) {
        ro.key = link::LinkKey{};
        ro.key->fill(0x5A);
        ro.tag_bytes = tag;
      }
      const link_sim::TransportRunResult run = link_sim::RunTransport(*medium, messages, ro);
      if (!run.setup_error.empty()) {
        std::printf("  %-17s %7zu %8s   unusable: %s\n", preset_name, m->packet_bytes,
                    std::to_string(tag).c_str(), run.setup_error.c_str());
        out["security"].push_back({{"modem", preset_name},
                                   {"packet_bytes", m->packet_bytes},
                                   {"tag_bytes", tag},
                                   {"sealed", tag > 0},
                                   {"usable", false},
                                   {"why", run.setup_error}});
        continue;
      }
      size_t delivered = 0;
      for (const auto& oc : run.outcomes) delivered += oc.delivered ? 1 : 0;
      if (delivered != messages.size()) {
        return Status::Unavailable(
            std::string("security case ") + preset_name + " tag " + std::to_string(tag) +
            ": delivered " + std::to_string(delivered) + " of " + std::to_string(messages.size()));
      }
      const double elapsed = run.last_delivery_s - run.first_offer_s;
      const double efficiency =
          elapsed > 0 ? 8.0 * static_cast<double>(run.app_bytes) / (m->bitrate_bps * elapsed) : 0;
      if (tag == 0) plain_efficiency = efficiency;
      const size_t overhead = tag == 0 ? 0 : tag + link::kCounterBudgetBytes - 4;
      std::printf("  %-17s %7zu %8s %10.3f %9.3f %12zu\n", preset_name, m->packet_bytes,
                  tag == 0 ? "plain" : std::to_string(tag).c_str(), efficiency,
                  efficiency / plain_efficiency, overhead);
      out["security"].push_back({{"modem", preset_name},
                                 {"packet_bytes", m->packet_bytes},
                                 {"tag_bytes", tag},
                                 {"sealed", tag > 0},
                                 {"usable", true},
                                 {"messages", messages.size()},
                                 {"message_bytes", bytes},
                                 {"efficiency", efficiency},
                                 {"vs_plain", efficiency / plain_efficiency},
                                 {"max_overhead_bytes_per_packet", overhead}});
    }
  }

  out["command_latency_bound_s"] = propagation_s + 2 * packet_s + 0.5;
  std::printf("  command latency bound (propagation + 2 packet times + 0.5 s): %.2f s\n",
              propagation_s + 2 * packet_s + 0.5);

  if (o.bin_dir.empty()) return out;
  // fls-link-sim on loopback: the throttle, then the relay's ceiling.
  const std::string work =
      (std::filesystem::temp_directory_path() / ("fls-bench-link-" + std::to_string(::getpid())))
          .string();
  std::filesystem::create_directories(work);
  auto throttle = TimeRelay(o.bin_dir, work, o.throttle_bps, 1024, o.throttle_frames, 4);
  if (!throttle.ok()) return throttle.status();
  const double error_pct = 100.0 * (throttle->measured_bps / throttle->configured_bps - 1.0);
  std::printf(
      "  throttle: configured %.0f bps, measured %.0f bps (%+.2f %%, %llu frames of 1,040 "
      "B over %.2f s)\n",
      throttle->configured_bps, throttle->measured_bps, error_pct,
      static_cast<unsigned long long>(throttle->frames), throttle->seconds);
  out["throttle"] = {{"configured_bps", throttle->configured_bps},
                     {"measured_bps", throttle->measured_bps},
                     {"error_pct", error_pct}};
  auto ceiling = TimeRelay(o.bin_dir, work, 1e11, 60000, o.relay_frames, 64);
  if (!ceiling.ok()) return ceiling.status();
  std::printf(
      "  relay ceiling: %.0f Mbps through fls-link-sim (%llu frames of 60 kB over %.2f s, "
      "a 100 Gbps channel)\n",
      ceiling->measured_bps / 1e6, static_cast<unsigned long long>(ceiling->frames),
      ceiling->seconds);
  out["relay"] = {{"measured_mbps", ceiling->measured_bps / 1e6},
                  {"frames", ceiling->frames},
                  {"frame_bytes", 60000 + kFrameHeaderBytes}};
  std::filesystem::remove_all(work);
  return out;
}

}  // namespace fls::bench
