#include "fls/linkbudget/sweep.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "fls/common/envelope.h"
#include "fls/common/files.h"
#include "fls/common/link/arq.h"
#include "fls/link_sim/medium.h"
#include "fls/link_sim/transport_run.h"
#include "fls/subsea/vehicle.h"

namespace fls::linkbudget {
namespace {

constexpr double kPingRateHz = 10.0;
using link_sim::Percentile;

// What the vehicle handed to the link, in order.
struct Sent {
  double at_s;
  wire::MessageKind kind;
  uint64_t partial_id;  // Partial mosaics only.
  std::vector<uint8_t> bytes;
};

Result<std::vector<Sent>> RunVehicle(const SweepOptions& o, uint32_t every, double bitrate_bps) {
  config::SubseaConfig c;
  auto* sim = c.mutable_sim();
  sim->set_scenario(o.scenario);
  sim->set_frames(o.frames);
  sim->set_seed(o.seed);
  sim->set_ping_rate_hz(kPingRateHz);
  sim->set_beams(256);
  sim->set_samples(512);
  c.mutable_mosaic()->set_cell_m(0.2);
  c.mutable_partials()->set_every_frames(every);
  c.mutable_atr()->set_send_threshold(o.send_threshold);
  if (o.deadline_s > 0) {
    c.mutable_link_budget()->set_bitrate_bps(bitrate_bps);
    c.mutable_link_budget()->set_deadline_s(o.deadline_s);
  }
  if (Status s = subsea::ValidateConfig(c); !s.ok()) return s;
  auto created = subsea::Vehicle::Create(c);
  if (!created.ok()) return created.status();
  subsea::Vehicle& v = *created.value();
  std::vector<Sent> sent;
  subsea::Vehicle::Outbox out;
  for (uint64_t k = 0;; ++k) {
    const double t = static_cast<double>(k) / kPingRateHz;
    const bool more = v.Ping(t, &out);
    for (auto& bytes : out) {
      auto env = ParseEnvelope(bytes);
      if (!env.ok()) return env.status();
      uint64_t id = 0;
      if (env->kind() == wire::KIND_PARTIAL_MOSAIC) {
        wire::PartialMosaic pm;
        if (Status s = ParsePayload(*env, &pm); !s.ok()) return s;
        id = pm.id();
      }
      sent.push_back({t, env->kind(), id, std::move(bytes)});
    }
    out.clear();
    if (!more) break;
  }
  return sent;
}

std::string Num(double v, int precision = 3) {
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%.*f", precision, v);
  return buf;
}

// ---------------------------------------------------------------------------------------------
// Plots: one panel per bit rate, one line per (loss, policy).

struct Series {
  std::string name;
  cv::Scalar colour;
  std::vector<cv::Point2d> points;
  bool markers = false;
};

// A tick step of 1, 2 or 5 times a power of ten giving about `n` ticks over `span`.
double TickStep(double span, int n) {
  const double raw = span / std::max(1, n);
  const double p = std::pow(10.0, std::floor(std::log10(std::max(raw, 1e-12))));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * p >= raw) return m * p;
  }
  return 10 * p;
}

std::string TickLabel(double v) {
  char buf[32];
  if (std::abs(v) >= 1000) {
    std::snprintf(buf, sizeof(buf), "%gk", v / 1000);
  } else {
    std::snprintf(buf, sizeof(buf), "%g", v);
  }
  return buf;
}

void DrawPanel(cv::Mat& img, cv::Rect r, const std::string& title, const std::string& xlabel,
               const std::string& ylabel, const std::vector<Series>& series) {
  double x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  bool any = false;
  for (const Series& s : series) {
    for (const cv::Point2d& p : s.points) {
      if (!std::isfinite(p.x) || !std::isfinite(p.y)) continue;
      x1 = any ? std::max(x1, p.x) : std::max(1.0, p.x);
      y1 = any ? std::max(y1, p.y) : std::max(1.0, p.y);
      any = true;
    }
  }
  y1 *= 1.05;
  const cv::Rect plot(r.x + 70, r.y + 30, r.width - 90, r.height - 75);
  cv::rectangle(img, plot, cv::Scalar(60, 60, 60), 1);
  auto to_px = [&](cv::Point2d p) {
    return cv::Point(static_cast<int>(plot.x + (p.x - x0) / (x1 - x0) * plot.width),
                     static_cast<int>(plot.y + plot.height - (p.y - y0) / (y1 - y0) * plot.height));
  };
  const double xs = TickStep(x1 - x0, 8), ys = TickStep(y1 - y0, 5);
  for (double x = 0; x <= x1 + 1e-9; x += xs) {
    const cv::Point a = to_px({x, y0});
    cv::line(img, a, {a.x, plot.y}, cv::Scalar(225, 225, 225), 1);
    cv::putText(img, TickLabel(x), {a.x - 12, a.y + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.42,
                cv::Scalar(40, 40, 40), 1, cv::LINE_AA);
  }
  for (double y = 0; y <= y1 + 1e-9; y += ys) {
    const cv::Point a = to_px({x0, y});
    cv::line(img, a, {plot.x + plot.width, a.y}, cv::Scalar(225, 225, 225), 1);
    cv::putText(img, TickLabel(y), {plot.x - 48, a.y + 5}, cv::FONT_HERSHEY_SIMPLEX, 0.42,
                cv::Scalar(40, 40, 40), 1, cv::LINE_AA);
  }
  cv::rectangle(img, plot, cv::Scalar(60, 60, 60), 1);
  cv::putText(img, title, {plot.x, r.y + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
  cv::putText(img, xlabel, {plot.x + plot.width / 2 - 60, plot.y + plot.height + 38},
              cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(40, 40, 40), 1, cv::LINE_AA);
  // The y label, written sideways along the left margin.
  int baseline = 0;
  const cv::Size ts = cv::getTextSize(ylabel, cv::FONT_HERSHEY_SIMPLEX, 0.45, 1, &baseline);
  cv::Mat label(ts.height + baseline + 4, ts.width + 4, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(label, ylabel, {2, ts.height + 1}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
              cv::Scalar(40, 40, 40), 1, cv::LINE_AA);
  cv::rotate(label, label, cv::ROTATE_90_COUNTERCLOCKWISE);
  const int ly = plot.y + std::max(0, (plot.height - label.rows) / 2);
  if (r.x + 2 + label.cols <= img.cols && ly + label.rows <= img.rows) {
    label.copyTo(img(cv::Rect(r.x + 2, ly, label.cols, label.rows)));
  }
  for (const Series& s : series) {
    std::vector<cv::Point> px;
    for (const cv::Point2d& p : s.points) {
      if (std::isfinite(p.x) && std::isfinite(p.y)) px.push_back(to_px(p));
    }
    if (px.size() > 1) cv::polylines(img, px, false, s.colour, 2, cv::LINE_AA);
    if (s.markers) {
      for (const cv::Point& p : px) cv::circle(img, p, 3, s.colour, cv::FILLED, cv::LINE_AA);
    }
  }
  // The legend on white, over the lines, at the top right.
  const int lw = 170, lh = 16 * static_cast<int>(series.size()) + 8;
  const cv::Rect legend(plot.x + plot.width - lw - 6, plot.y + 6, lw, lh);
  cv::rectangle(img, legend, cv::Scalar(255, 255, 255), cv::FILLED);
  cv::rectangle(img, legend, cv::Scalar(180, 180, 180), 1);
  int legend_y = legend.y + 16;
  for (const Series& s : series) {
    cv::line(img, {legend.x + 6, legend_y - 4}, {legend.x + 30, legend_y - 4}, s.colour, 2);
    cv::putText(img, s.name, {legend.x + 36, legend_y}, cv::FONT_HERSHEY_SIMPLEX, 0.42,
                cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
    legend_y += 16;
  }
}

const cv::Scalar kColours[] = {{200, 80, 30},  {40, 140, 230}, {60, 170, 60}, {30, 30, 200},
                               {160, 60, 160}, {0, 160, 200},  {120, 120, 0}, {90, 90, 90}};

}  // namespace

ModemChoice ModemFor(double bitrate_bps) {
  if (bitrate_bps <= 100) return {32, 0.5};
  if (bitrate_bps <= 1000) return {192, 0.5};
  return {2048, 0.5};
}

Result<nlohmann::json> RunSweep(const SweepOptions& o) {
  if (o.bitrates_bps.empty() || o.losses.empty() || o.every_frames.empty()) {
    return Status::InvalidArgument("--bitrates, --losses and --every need at least one value");
  }
  for (double b : o.bitrates_bps) {
    if (!(b > 0)) return Status::InvalidArgument("--bitrates: " + Num(b, 1) + " is not > 0");
  }
  for (double l : o.losses) {
    if (!(l >= 0 && l < 1))
      return Status::InvalidArgument("--losses: " + Num(l) + " not in [0, 1)");
  }
  for (uint32_t e : o.every_frames) {
    if (e < 1) return Status::InvalidArgument("--every: a partial every 0 frames");
  }
  if (o.frames < 1) return Status::InvalidArgument("--frames must be >= 1");
  if (o.out_dir.empty()) return Status::InvalidArgument("--out DIR is required");
  if (Status s = EnsureDirectory(o.out_dir); !s.ok()) return s;

  std::ostringstream runs_csv, partials_csv, backlog_csv;
  runs_csv << "run,bitrate_bps,loss,every_frames,budget_deadline_s,packet_bytes,mission_s,"
              "messages,partials,partials_delivered,partials_expired,partials_refused,partial_kb,"
              "latency_p50_s,"
              "latency_p95_s,latency_max_s,backlog_max_kb,last_delivery_s\n";
  partials_csv << "run,bitrate_bps,loss,every_frames,partial_id,bytes,trigger_s,delivered_s,"
                  "latency_s,delivered\n";
  backlog_csv << "run,bitrate_bps,loss,every_frames,t_s,backlog_kb\n";
  nlohmann::json out = {{"runs", nlohmann::json::array()}};
  std::map<double, std::vector<Series>> latency_panels, backlog_panels;
  // The vehicle's output depends on the bit rate only through the link budget.
  std::map<std::pair<uint32_t, double>, std::vector<Sent>> vehicle_runs;
  int run = 0;
  std::printf("%4s %8s %5s %6s %8s %9s %8s %9s %9s %9s %10s\n", "run", "bps", "loss", "every",
              "partials", "delivered", "refused", "p50_s", "p95_s", "max_s", "backlog_kB");
  for (double bitrate : o.bitrates_bps) {
    for (uint32_t every : o.every_frames) {
      const double key_rate = o.deadline_s > 0 ? bitrate : 0.0;
      auto cached = vehicle_runs.find({every, key_rate});
      if (cached == vehicle_runs.end()) {
        auto sent = RunVehicle(o, every, bitrate);
        if (!sent.ok()) return sent.status();
        cached = vehicle_runs.emplace(std::make_pair(every, key_rate), std::move(*sent)).first;
      }
      const std::vector<Sent>& sent = cached->second;
      const double mission_s = static_cast<double>(o.frames) / kPingRateHz;
      for (double loss : o.losses) {
        ++run;
        link_sim::ModemConfig modem;
        const ModemChoice choice = ModemFor(bitrate);
        modem.bitrate_bps = bitrate;
        modem.packet_bytes = choice.packet_bytes;
        modem.turnaround_s = choice.turnaround_s;
        modem.distance_m = o.distance_m;
        link_sim::ImpairmentConfig imp;
        if (loss > 0) imp.loss = link_sim::IidLoss{.loss_probability = loss};
        auto medium = link_sim::Medium::Create(modem, imp, o.seed);
        if (!medium.ok()) return medium.status();
        std::vector<link_sim::TransportMessage> messages;
        for (size_t i = 0; i < sent.size(); ++i) {
          const double ttl = sent[i].kind == wire::KIND_PARTIAL_MOSAIC ? o.mosaic_ttl_s : 600.0;
          const int rank = sent[i].kind == wire::KIND_PARTIAL_MOSAIC ? link::kRankPartialMosaic
                           : sent[i].kind == wire::KIND_COMMAND_ACK  ? link::kRankAck
                                                                     : link::kRankStatus;
          messages.push_back({link_sim::End::kSubsea, static_cast<uint64_t>(i + 1), sent[i].at_s,
                              ttl, sent[i].bytes, rank});
        }
        link_sim::TransportRunOptions ro;
        ro.sample_every_s = std::max(1.0, (mission_s + o.mosaic_ttl_s) / 400.0);
        ro.until_s = mission_s + o.mosaic_ttl_s + 600.0;
        const link_sim::TransportRunResult r = link_sim::RunTransport(*medium, messages, ro);
        std::vector<double> latencies;
        uint64_t partials = 0, delivered = 0, expired = 0, refused = 0, partial_bytes = 0;
        Series lat{"loss " + Num(loss, 2) + ", every " + std::to_string(every), {}, {}, true};
        for (size_t i = 0; i < sent.size(); ++i) {
          if (sent[i].kind != wire::KIND_PARTIAL_MOSAIC) continue;
          ++partials;
          partial_bytes += sent[i].bytes.size();
          const link_sim::TransportOutcome& oc = r.outcomes[i];
          const double latency = oc.delivered ? oc.delivered_s - sent[i].at_s : NAN;
          if (oc.delivered) {
            ++delivered;
            latencies.push_back(latency);
            lat.points.push_back({sent[i].at_s, latency});
          } else if (oc.refused) {
            ++refused;
          } else {
            ++expired;
          }
          partials_csv << run << "," << bitrate << "," << loss << "," << every << ","
                       << sent[i].partial_id << "," << sent[i].bytes.size() << ","
                       << Num(sent[i].at_s) << "," << (oc.delivered ? Num(oc.delivered_s) : "")
                       << "," << (oc.delivered ? Num(latency) : "") << "," << (oc.delivered ? 1 : 0)
                       << "\n";
        }
        Series back{lat.name, {}, {}, false};
        double backlog_max = 0;
        for (const link_sim::BacklogSample& b : r.backlog) {
          const double kb = static_cast<double>(b.subsea_bytes) / 1000.0;
          backlog_max = std::max(backlog_max, kb);
          back.points.push_back({b.t_s, kb});
          backlog_csv << run << "," << bitrate << "," << loss << "," << every << ","
                      << Num(b.t_s, 1) << "," << Num(kb) << "\n";
        }
        const int colour = static_cast<int>(latency_panels[bitrate].size()) % 8;
        lat.colour = back.colour = kColours[colour];
        latency_panels[bitrate].push_back(lat);
        backlog_panels[bitrate].push_back(back);
        const double p50 = Percentile(latencies, 0.5), p95 = Percentile(latencies, 0.95),
                     pmax = Percentile(latencies, 1.0);
        runs_csv << run << "," << bitrate << "," << loss << "," << every << "," << o.deadline_s
                 << "," << modem.packet_bytes << "," << Num(mission_s, 1) << "," << sent.size()
                 << "," << partials << "," << delivered << "," << expired << "," << refused << ","
                 << Num(static_cast<double>(partial_bytes) / 1000.0) << "," << Num(p50) << ","
                 << Num(p95) << "," << Num(pmax) << "," << Num(backlog_max) << ","
                 << Num(r.last_delivery_s, 1) << "\n";
        std::printf("%4d %8.0f %5.2f %6u %8llu %9llu %8llu %9.1f %9.1f %9.1f %10.1f\n", run,
                    bitrate, loss, every, static_cast<unsigned long long>(partials),
                    static_cast<unsigned long long>(delivered),
                    static_cast<unsigned long long>(refused), p50, p95, pmax, backlog_max);
        auto finite = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nullptr; };
        out["runs"].push_back({{"run", run},
                               {"bitrate_bps", bitrate},
                               {"loss", loss},
                               {"every_frames", every},
                               {"packet_bytes", modem.packet_bytes},
                               {"partials", partials},
                               {"partials_delivered", delivered},
                               {"partials_expired", expired},
                               {"partials_refused", refused},
                               {"partial_kb", static_cast<double>(partial_bytes) / 1000.0},
                               {"latency_p50_s", finite(p50)},
                               {"latency_p95_s", finite(p95)},
                               {"latency_max_s", finite(pmax)},
                               {"backlog_max_kb", backlog_max}});
      }
    }
  }
  for (const auto& [name, text] : {std::pair<std::string, std::string>{"runs.csv", runs_csv.str()},
                                   {"partials.csv", partials_csv.str()},
                                   {"backlog.csv", backlog_csv.str()}}) {
    if (Status s = WriteFileAtomic(o.out_dir + "/" + name, text); !s.ok()) return s;
  }
  // One panel per bit rate, stacked.
  auto draw = [&](const std::map<double, std::vector<Series>>& panels, const std::string& file,
                  const std::string& what, const std::string& ylabel) -> Status {
    const int w = 1000, h = 330;
    cv::Mat img(h * static_cast<int>(panels.size()), w, CV_8UC3, cv::Scalar(255, 255, 255));
    int i = 0;
    for (const auto& [bitrate, series] : panels) {
      const ModemChoice m = ModemFor(bitrate);
      char head[160];
      std::snprintf(
          head, sizeof(head), "%g bps, %zu B packets, half duplex, %g m%s: ", bitrate,
          m.packet_bytes, o.distance_m,
          o.deadline_s > 0 ? (", link budget " + Num(o.deadline_s, 0) + " s").c_str() : "");
      DrawPanel(img, cv::Rect(0, i * h, w, h), head + what, "mission time (s)", ylabel, series);
      ++i;
    }
    const std::string path = o.out_dir + "/" + file;
    if (!cv::imwrite(path, img)) return Status::IoError("cannot write " + path);
    return Status::Ok();
  };
  if (Status s = draw(latency_panels, "latency.png", "trigger to operator, per partial mosaic",
                      "latency (s)");
      !s.ok()) {
    return s;
  }
  if (Status s = draw(backlog_panels, "backlog.png", "the vehicle's link backlog", "backlog (kB)");
      !s.ok()) {
    return s;
  }
  return out;
}

}  // namespace fls::linkbudget
