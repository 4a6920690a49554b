// fls-fuzz-seeds CORPUS_DIR: writes the generated seeds of every fuzz target into
// CORPUS_DIR/<target>/ (tests/fuzz/corpus in the repository), made with the project's own
// encoders and writers, so that the fuzzers start from real encodings. Deterministic; rewrites
// its own files and leaves any other (the inputs that once found a bug) alone. Small: a few KB
// per target. Exit 0, or 1 with a message when a file cannot be written.
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <span>
#include <string>
#include <vector>

#include "fls/common/envelope.h"
#include "fls/common/framing.h"
#include "fls/common/image_codec.h"
#include "fls/common/link/arq.h"
#include "fls/common/link/packet.h"
#include "fls/common/link/seal.h"
#include "fls/common/recording.h"
#include "fls/testing/oculus_ping.h"
#include "fuzz_support.h"

namespace fls {
namespace {

namespace fs = std::filesystem;
using Bytes = std::vector<uint8_t>;

class Writer {
 public:
  explicit Writer(fs::path root) : root_(std::move(root)) {}

  void Write(const std::string& target, const std::string& name, std::span<const uint8_t> b) {
    const fs::path dir = root_ / target;
    std::error_code ec;
    fs::create_directories(dir, ec);
    std::ofstream out(dir / name, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
    if (!out) {
      std::fprintf(stderr, "fls-fuzz-seeds: cannot write %s\n", (dir / name).c_str());
      ok_ = false;
    }
  }
  void Write(const std::string& target, const std::string& name, const std::string& text) {
    Write(target, name, {reinterpret_cast<const uint8_t*>(text.data()), text.size()});
  }
  bool ok() const { return ok_; }

 private:
  fs::path root_;
  bool ok_ = true;
};

Bytes Concat(const std::vector<Bytes>& parts) {
  Bytes out;
  for (const Bytes& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}

Bytes Text(const std::string& s) { return {s.begin(), s.end()}; }

Bytes Envelope(const google::protobuf::MessageLite& payload, wire::MessageKind kind,
               uint32_t destination = 1, uint64_t message_id = 1) {
  return MakeEnvelope(kVesselId, destination, message_id, kind, 12.5, payload);
}

// One command of each action, numbered from `first_id`, for the vehicle near its origin
// (43.095 N, 5.93 E).
std::vector<wire::Command> Commands(uint64_t first_id) {
  std::vector<wire::Command> out(5);
  for (size_t i = 0; i < out.size(); ++i) out[i].set_id(first_id + i);
  out[0].mutable_set_range()->set_range_m(15);
  out[1].mutable_set_tilt()->set_tilt_deg(20);
  out[2].mutable_set_publishing()->set_every_frames(5);
  out[2].mutable_set_publishing()->set_quality(70);
  auto* d = out[3].mutable_request_detail();
  d->mutable_box()->set_min_lat_deg(43.0945);
  d->mutable_box()->set_max_lat_deg(43.0955);
  d->mutable_box()->set_min_lon_deg(5.9295);
  d->mutable_box()->set_max_lon_deg(5.9305);
  d->set_cell_m(0.4);
  auto* g = out[4].mutable_go_back();
  g->set_lat_deg(43.0952);
  g->set_lon_deg(5.9302);
  g->set_radius_m(20);
  g->set_pattern(wire::GoBack::CIRCLE);
  return out;
}

void FrameSeeds(Writer& w) {
  const std::string t = "frame_decoder";
  wire::Command c = Commands(7)[0];
  const Bytes envelope = Envelope(c, wire::KIND_COMMAND);
  w.Write(t, "one_frame", EncodeFrame(envelope));
  auto data = link::FragmentMessage(3, envelope, 32);
  const Bytes packet = link::EncodePacket(data.value().front());
  w.Write(
      t, "stream",
      Concat({EncodeFrame({}), EncodeFrame(packet, kFrameModemPacket), Text("garbage F then FL"),
              EncodeFrame(Text("x"), kFrameModemControl), EncodeFrame(envelope)}));
  Bytes truncated = EncodeFrame(envelope);
  truncated.resize(truncated.size() - 3);
  w.Write(t, "truncated", truncated);
  Bytes corrupt = EncodeFrame(envelope);
  corrupt[kFrameHeaderBytes + 2] ^= 0x10;
  w.Write(t, "payload_crc", Concat({corrupt, EncodeFrame(Text("after"))}));
  w.Write(t, "oversized", EncodeFrame(Bytes(4097, 0x42)));
}

// Reassembler inputs: chunks of an op byte (seconds to advance; 0x80: raw) and a packet whose
// CRC the target appends.
class PacketScript {
 public:
  void Add(const Bytes& packet_with_crc, uint8_t seconds = 1) {
    Bytes chunk = {seconds};
    chunk.insert(chunk.end(), packet_with_crc.begin(),
                 packet_with_crc.end() - static_cast<std::ptrdiff_t>(link::kPacketCrcBytes));
    fuzz::AppendChunk(&bytes_, chunk);
  }
  void AddRaw(const Bytes& packet, uint8_t seconds = 1) {
    Bytes chunk = {static_cast<uint8_t>(0x80 | seconds)};
    chunk.insert(chunk.end(), packet.begin(), packet.end());
    fuzz::AppendChunk(&bytes_, chunk);
  }
  const Bytes& bytes() const { return bytes_; }

 private:
  Bytes bytes_;
};

// What a real sender puts on the modem for `messages`, `packet_bytes` at a time.
std::vector<Bytes> SenderPackets(const std::vector<Bytes>& messages, size_t packet_bytes,
                                 size_t fec_group) {
  link::ArqSenderConfig config;
  config.packet_bytes = packet_bytes;
  config.batch_packets = 16;
  config.fec_group = fec_group;
  config.fec_min_rank = 0;
  link::ArqSender sender(config);
  for (size_t i = 0; i < messages.size(); ++i) {
    const Status s = sender.Send(Seconds(0), 100 + i, messages[i], 600.0, 0);
    FLS_FUZZ_CHECK(s.ok(), s.message());
  }
  std::vector<Bytes> out;
  while (auto p = sender.NextPacket(Seconds(0))) out.push_back(std::move(*p));
  return out;
}

void ReassemblerSeeds(Writer& w) {
  const std::string t = "reassembler";
  const Bytes message = Envelope(Commands(1)[3], wire::KIND_COMMAND);
  {
    PacketScript s;
    for (const Bytes& p : SenderPackets({Text("short")}, 64, 0)) s.Add(p);
    w.Write(t, "single", s.bytes());
  }
  {
    PacketScript s;
    for (const Bytes& p : SenderPackets({message, Text("second message")}, 48, 0)) s.Add(p);
    w.Write(t, "in_order", s.bytes());
  }
  {
    // All but the first fragment backwards and a duplicate; a silence that expires the
    // partial; then every fragment backwards again, which completes it.
    const std::vector<Bytes> packets = SenderPackets({message}, 40, 0);
    PacketScript s;
    for (auto it = packets.rbegin(); it + 1 != packets.rend(); ++it) s.Add(*it, 0);
    s.Add(packets.back(), 0);
    for (auto it = packets.rbegin(); it != packets.rend(); ++it)
      s.Add(*it, it == packets.rbegin() ? 60 : 1);
    w.Write(t, "reordered", s.bytes());
  }
  {
    // Erasure coding: one fragment of each group lost, rebuilt from the group's repair.
    const std::vector<Bytes> packets = SenderPackets({message}, 48, 2);
    PacketScript s;
    for (size_t i = 0; i < packets.size(); ++i) {
      if (i != 1) s.Add(packets[i]);
    }
    w.Write(t, "repair", s.bytes());
  }
  {
    PacketScript s;
    const std::vector<Bytes> packets = SenderPackets({Text("abc")}, 64, 0);
    Bytes garbled = packets.front();
    garbled[1] ^= 0x04;
    s.AddRaw(garbled);
    const link::AckPacket ack{.echo_poll_id = 1, .hold_ms = 20, .more = false, .entries = {}};
    s.Add(link::EncodePacket(ack));
    s.Add(packets.front());
    w.Write(t, "refused", s.bytes());
  }
}

SonarFrame SmallFrame(uint64_t ping_id, int type) {
  SonarFrame f;
  f.ping_id = ping_id;
  f.timestamp_s = 0.25 * static_cast<double>(ping_id);
  f.image = cv::Mat(6, 4, type);
  for (int r = 0; r < f.image.rows; ++r) {
    for (int c = 0; c < f.image.cols; ++c) {
      if (type == CV_8UC1) {
        f.image.at<uint8_t>(r, c) = static_cast<uint8_t>(r * 40 + c);
      } else {
        f.image.at<uint16_t>(r, c) = static_cast<uint16_t>(r * 4000 + c);
      }
    }
  }
  f.bearings_deg = {-30, -10, 10, 30};
  f.range_resolution_m = 0.5;
  f.settings.range_m = 3;
  f.sonar_model = "sim";
  if (ping_id % 2 == 0) {
    NavSample n;
    n.lat_deg = 43.095;
    n.lon_deg = 5.93;
    n.heading_deg = 90;
    n.source = NavSource::kDgps;
    f.nav = n;
  }
  return f;
}

// The bytes of a recording of `frames`; Close()d (with its End record) when `close`.
Bytes Recording(const fs::path& scratch, int frames, bool compress, bool close) {
  const fs::path path = scratch / "seed.flsrec";
  RecordingHeader header;
  header.writer = "fls-fuzz-seeds";
  header.sonar_model = "sim";
  header.mission_origin = geo::LatLon{43.095, 5.93};
  header.metadata_json = R"({"seed": true})";
  {
    auto writer = RecordingWriter::Create(path.string(), header, {.compress = compress});
    FLS_FUZZ_CHECK(writer.ok(), writer.status().message());
    for (int i = 0; i < frames; ++i) {
      const Status s = writer->Append(SmallFrame(i, i % 2 ? CV_16UC1 : CV_8UC1));
      FLS_FUZZ_CHECK(s.ok(), s.message());
    }
    if (close) FLS_FUZZ_CHECK(writer->Close().ok(), "close");
  }
  std::ifstream in(path, std::ios::binary);
  Bytes bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  fs::remove(path);
  return bytes;
}

void RecordingSeeds(Writer& w, const fs::path& scratch) {
  const std::string t = "recording_reader";
  w.Write(t, "two_frames_zstd", Recording(scratch, 2, true, true));
  w.Write(t, "two_frames_raw", Recording(scratch, 2, false, true));
  w.Write(t, "empty", Recording(scratch, 0, false, true));
  w.Write(t, "no_end_record", Recording(scratch, 1, false, false));
}

void OculusSeeds(Writer& w) {
  using test::BuildOtherMessage;
  using test::BuildSimplePing;
  const std::string t = "oculus_reader";
  test::PingSpec v1;
  v1.rows = 6;
  v1.beams = 4;
  w.Write(t, "v1_8bit", BuildSimplePing(v1));
  test::PingSpec v2 = v1;
  v2.version = 2;
  v2.bytes_per_sample = 2;
  v2.gain_sent = true;
  v2.ping_id = 4243;
  w.Write(t, "v2_16bit_gains", BuildSimplePing(v2));
  test::PingSpec descending = v1;
  descending.bearings = {1500, 500, -500, -1500};
  descending.ping_id = 4244;
  w.Write(t, "log",
          Concat({BuildSimplePing(v1), BuildOtherMessage(0x80, 11), BuildSimplePing(descending)}));
}

void CommandSeeds(Writer& w) {
  const std::string t = "command_decoder";
  const char* names[] = {"set_range", "set_tilt", "set_publishing", "request_detail", "go_back"};
  const std::vector<wire::Command> commands = Commands(1);
  for (size_t i = 0; i < commands.size(); ++i) {
    w.Write(t, names[i], Envelope(commands[i], wire::KIND_COMMAND));
  }
  wire::CommandAck ack;
  ack.set_command_id(3);
  ack.set_result(wire::CommandAck::ACCEPTED);
  ack.set_reason("from the next ping");
  w.Write(t, "command_ack", Envelope(ack, wire::KIND_COMMAND_ACK, kVesselId));
}

void ConsoleSeeds(Writer& w) {
  const std::string t = "console_input";
  auto tile = [](const std::string& target) { return Text(std::string(1, '\0') + target); };
  auto command = [](const std::string& json, bool with_frame = true) {
    return Text(std::string(1, with_frame ? '\x03' : '\x01') + json);
  };
  w.Write(t, "tile", tile("/tiles/0/3/-2.png"));
  w.Write(t, "tile_query", tile("/tiles/-6/-1/0.png?v=12"));
  w.Write(t, "go_back",
          command(R"({"kind":"go_back","x":120.5,"y":-40,"radius_m":25,)"
                  R"("pattern":"cross"})"));
  w.Write(t, "go_back_lat_lon",
          command(R"({"kind":"go_back","lat":43.1,"lon":5.93,"radius_m":0})", false));
  w.Write(t, "request_detail",
          command(R"({"kind":"request_detail","x0":10,"y0":20,"x1":60,)"
                  R"("y1":-15,"cell_m":0.1,"quality":80})"));
  w.Write(t, "set_range", command(R"({"kind":"set_range","range_m":40})"));
  w.Write(t, "set_tilt", command(R"({"kind":"set_tilt","tilt_deg":15})"));
}

// The console_request target's secret (console_request_fuzz.cc), so that seeds reach past it.
constexpr const char* kConsoleFuzzSecret =
    "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";

void ConsoleRequestSeeds(Writer& w) {
  const std::string t = "console_request";
  const std::string auth = std::string("Authorization: Bearer ") + kConsoleFuzzSecret + "\r\n";
  const std::string cookie = std::string("Cookie: fls_console_8080=") + kConsoleFuzzSecret + "\r\n";
  auto http = [](const std::string& text, bool lan = false) {
    return std::string(1, lan ? '\x02' : '\0') + text;
  };
  auto ws = [](const std::string& json) { return std::string(1, '\x01') + json; };
  w.Write(t, "get_state",
          http("GET /api/state HTTP/1.1\r\nHost: 127.0.0.1:8080\r\n" + auth + "\r\n"));
  w.Write(t, "get_page_cookie",
          http("GET /?vehicle=auv-1 HTTP/1.1\r\nHost: localhost:8080\r\n" + cookie + "\r\n"));
  w.Write(t, "login",
          http(std::string("GET /login?token=") + kConsoleFuzzSecret +
               "&vehicle=auv-2 HTTP/1.1\r\nHost: 127.0.0.1:8080\r\n\r\n"));
  const std::string command = R"({"kind":"set_tilt","tilt_deg":11})";
  w.Write(
      t, "post_command",
      http("POST /api/commands HTTP/1.1\r\nHost: 192.168.1.20:8080\r\nOrigin: "
           "http://192.168.1.20:8080\r\nContent-Type: application/json\r\n" +
               cookie + "Content-Length: " + std::to_string(command.size()) + "\r\n\r\n" + command,
           true));
  w.Write(t, "post_cross_origin_text",
          http("POST /api/commands HTTP/1.1\r\nHost: 127.0.0.1:8080\r\nOrigin: "
               "http://evil.example\r\nContent-Type: text/plain\r\nContent-Length: " +
               std::to_string(command.size()) + "\r\n\r\n" + command));
  w.Write(t, "upgrade",
          http("GET /ws HTTP/1.1\r\nHost: 127.0.0.1:8080\r\nConnection: Upgrade\r\nUpgrade: "
               "websocket\r\nSec-WebSocket-Version: 13\r\nSec-WebSocket-Key: "
               "dGhlIHNhbXBsZSBub25jZQ==\r\nOrigin: http://127.0.0.1:8080\r\n" +
               cookie + "\r\n"));
  w.Write(t, "rebinding",
          http("GET /api/state HTTP/1.1\r\nHost: attacker.example\r\n" + auth + "\r\n"));
  w.Write(t, "ws_command",
          ws(R"({"op":"command","request_id":3,"vehicle":"auv-1",)"
             R"("command":{"kind":"set_range","range_m":30}})"));
  w.Write(t, "ws_select", ws(R"({"op":"select","vehicle":"auv-2"})"));
  w.Write(t, "ws_state", ws(R"({"op":"state"})"));
}

void VehicleSeeds(Writer& w) {
  const std::string t = "vehicle_command";
  const std::vector<wire::Command> commands = Commands(1);
  const char* names[] = {"set_range", "set_tilt", "set_publishing", "request_detail", "go_back"};
  Bytes all;
  for (size_t i = 0; i < commands.size(); ++i) {
    const Bytes env = Envelope(commands[i], wire::KIND_COMMAND, 1, i + 1);
    Bytes one;
    fuzz::AppendChunk(&one, env);
    w.Write(t, names[i], one);
    fuzz::AppendChunk(&all, env);
  }
  // A repeat, one for another vehicle, a status from the vehicle itself, and an id 0.
  fuzz::AppendChunk(&all, Envelope(commands[0], wire::KIND_COMMAND, 1, 9));
  fuzz::AppendChunk(&all, Envelope(commands[1], wire::KIND_COMMAND, 2, 10));
  wire::VehicleStatus status;
  status.set_frames_processed(3);
  fuzz::AppendChunk(&all, Envelope(status, wire::KIND_VEHICLE_STATUS, 1, 11));
  wire::Command zero = commands[0];
  zero.set_id(0);
  fuzz::AppendChunk(&all, Envelope(zero, wire::KIND_COMMAND, 1, 12));
  w.Write(t, "mission", all);
}

}  // namespace
}  // namespace fls

namespace fls {
namespace {

// Genuine packets and messages sealed by the vehicle under seal_open_fuzz.cc's key.
void SealSeeds(Writer& w) {
  link::LinkKey key{};
  for (size_t i = 0; i < key.size(); ++i) key[i] = static_cast<uint8_t>(0xA5 ^ (i * 29));
  auto vehicle =
      link::Sealer::Create(key, {.self = link::Role::kVehicle, .tag_bytes = 16}, {}, nullptr);
  FLS_FUZZ_CHECK(vehicle.ok(), vehicle.status().message());
  const std::vector<Bytes> packets = SenderPackets({Text("a command, sealed")}, 48, 0);
  Bytes in_order, replayed, message;
  for (const Bytes& p : packets) {
    const Bytes sealed = (*vehicle)->SealPacket(p).value();
    fuzz::AppendChunk(&in_order, sealed);
    fuzz::AppendChunk(&replayed, sealed);
    fuzz::AppendChunk(&replayed, sealed);
  }
  fuzz::AppendChunk(&message, (*vehicle)->SealMessage(Text("a whole message")).value());
  w.Write("seal_open", "in_order", in_order);
  w.Write("seal_open", "replayed", replayed);
  w.Write("seal_open", "message", message);
  Bytes plain;
  for (const Bytes& p : packets) fuzz::AppendChunk(&plain, p);
  w.Write("seal_open", "plaintext", plain);
}

}  // namespace
}  // namespace fls

namespace fls {
namespace {

// What reaches the station's intake: partial mosaics near and far (the adversarial trial's
// three, across one UTM zone), a duplicate, a status with a fix, from the vehicle to the vessel.
void PartialIntakeSeeds(Writer& w) {
  const std::string t = "partial_intake";
  auto partial = [](uint64_t id, double easting_m, double northing_m, double cell_m, int side) {
    wire::PartialMosaic p;
    p.set_id(id);
    p.set_vehicle_id(1);
    p.set_first_frame(10 * id);
    p.set_last_frame(10 * id + 9);
    auto* g = p.mutable_georef();
    g->set_utm_zone(31);
    g->set_utm_north(true);
    g->set_top_left_easting_m(std::round(easting_m / cell_m) * cell_m);
    g->set_top_left_northing_m(std::round(northing_m / cell_m) * cell_m);
    g->set_cell_m(cell_m);
    p.set_width_cells(side);
    p.set_height_cells(side);
    p.set_codec(wire::CODEC_PNG);
    const cv::Mat image(side, side, CV_8UC1, cv::Scalar(static_cast<double>(40 + 20 * id)));
    auto png = EncodeGrey(image, GreyCodec::kPng, 0);
    FLS_FUZZ_CHECK(png.ok(), png.status().message());
    p.set_image(std::string(png->begin(), png->end()));
    return p;
  };
  auto from_vehicle = [](const google::protobuf::MessageLite& m, wire::MessageKind kind,
                         uint64_t id) { return MakeEnvelope(1, kVesselId, id, kind, 12.5, m); };
  Bytes trial, near;
  const wire::PartialMosaic first = partial(1, 656000, 4773000, 0.2, 8);
  fuzz::AppendChunk(&trial, from_vehicle(first, wire::KIND_PARTIAL_MOSAIC, 1));
  fuzz::AppendChunk(
      &trial, from_vehicle(partial(2, 200000, 9000000, 0.2, 8), wire::KIND_PARTIAL_MOSAIC, 2));
  fuzz::AppendChunk(&trial,
                    from_vehicle(partial(3, 830000, 100, 0.2, 8), wire::KIND_PARTIAL_MOSAIC, 3));
  w.Write(t, "trial_far_partials", trial);
  wire::VehicleStatus status;
  status.mutable_pose()->set_lat_deg(43.095);
  status.mutable_pose()->set_lon_deg(5.93);
  status.set_partial_mosaics_sent(3);
  fuzz::AppendChunk(&near, from_vehicle(status, wire::KIND_VEHICLE_STATUS, 1));
  fuzz::AppendChunk(
      &near, from_vehicle(partial(1, 737000, 4775000, 0.1, 16), wire::KIND_PARTIAL_MOSAIC, 2));
  fuzz::AppendChunk(
      &near, from_vehicle(partial(2, 737001.6, 4775000, 0.1, 16), wire::KIND_PARTIAL_MOSAIC, 3));
  fuzz::AppendChunk(&near, from_vehicle(partial(2, 737001.6, 4775000, 0.1, 16),
                                        wire::KIND_PARTIAL_MOSAIC, 4));  // A duplicate.
  wire::PartialMosaic coarse = partial(3, 737000, 4775000, 2.0, 4);
  coarse.set_detail(true);
  fuzz::AppendChunk(&near, from_vehicle(coarse, wire::KIND_PARTIAL_MOSAIC, 5));
  w.Write(t, "status_then_partials", near);
}

}  // namespace
}  // namespace fls

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fls-fuzz-seeds CORPUS_DIR (tests/fuzz/corpus)\n");
    return 1;
  }
  namespace fs = std::filesystem;
  const fs::path root = argv[1];
  std::error_code ec;
  const fs::path scratch =
      fs::temp_directory_path(ec) / ("fls-fuzz-seeds-" + std::to_string(getpid()));
  fs::create_directories(scratch, ec);
  fls::Writer w(root);
  fls::FrameSeeds(w);
  fls::ReassemblerSeeds(w);
  fls::RecordingSeeds(w, scratch);
  fls::OculusSeeds(w);
  fls::CommandSeeds(w);
  fls::ConsoleSeeds(w);
  fls::ConsoleRequestSeeds(w);
  fls::VehicleSeeds(w);
  fls::SealSeeds(w);
  fls::PartialIntakeSeeds(w);
  fs::remove_all(scratch, ec);
  if (!w.ok()) return 1;
  std::printf("fls-fuzz-seeds: seeds written under %s\n", root.c_str());
  return 0;
}
