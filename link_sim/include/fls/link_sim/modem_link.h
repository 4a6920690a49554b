// fls-link-sim's modem mode (issue 6, items 1-3): whole link frames cut into modem packets that
// cross a shared link_sim::Medium, as pure logic over mission time (no sockets, no timers), so
// tests drive it with a ManualClock and the Relay drives it from its timers.
//
// Each direction is a simple in-order byte stream without ARQ: a frame (header + payload, as
// common/framing encodes it) is sliced into packets of at most modem.packet_bytes; the receiving
// end appends the packets in the order they arrive (lost ones missing, corrupted, duplicated and
// reordered ones as they come) and decodes frames from the result. The decoder resynchronises on
// the next frame magic, so a lost or corrupted packet costs the frame it belongs to (and, when it
// held a frame's tail, often the next frame too), as on a real modem without ARQ.
//
// A daemon that runs the reliable transport (common/link/transport.h) sends its own packets
// instead (OfferPacket): each crosses the medium as it is and arrives as it is (lost, corrupted,
// duplicated or late as the medium decides), for the far end's ARQ to sort out.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fls/common/clock.h"
#include "fls/common/framing.h"
#include "fls/common/status.h"
#include "fls/link_sim/channel.h"
#include "fls/link_sim/medium.h"
#include "fls/proto/config.pb.h"

namespace fls::link_sim {

// What a LinkSimConfig with `modem` set asks for.
struct MediumSettings {
  std::string preset;            // The ModemPreset name.
  ModemConfig modem;             // The preset, with distance_m, sound_speed_mps, bitrate_bps and
                                 // full_duplex from the config where set.
  ImpairmentConfig impairments;  // The same for both directions.
  uint64_t seed = 1;
};

// The settings of `config` (whose `modem` must be non-empty), or InvalidArgument naming the
// config field ("impairments.loss_probability must be in [0, 1] (got 2)").
Result<MediumSettings> MediumSettingsFromConfig(const config::LinkSimConfig& config);

// True if `config` asks for any impairment or modem override (fields only a modem uses); the
// defaults --print-config fills in do not count.
bool UsesModemFields(const config::LinkSimConfig& config);

class ModemLink {
 public:
  // `max_frame_bytes`: the receivers' frame decoder limit. `max_queued_packets` (>= 1): packets
  // waiting per end; a frame that would overflow it is dropped whole. `settings` must be valid.
  static Result<ModemLink> Create(const MediumSettings& settings, size_t max_frame_bytes,
                                  size_t max_queued_packets);

  // Frames `payload` and queues its packets for `from` to send at mission time `now`. False
  // (and counted as frames_dropped) if the transmit queue cannot take the whole frame.
  bool OfferFrame(Seconds now, End from, std::span<const uint8_t> payload);
  // Queues one modem packet of `from`'s transport as it is. InvalidArgument (empty, or larger
  // than the preset's packet_bytes) or Unavailable (the transmit queue is full); both are
  // counted as frames_dropped.
  Status OfferPacket(Seconds now, End from, std::vector<uint8_t> packet);

  // What arrived at `at` by `now`, in order: payloads of decoded frames (flags 0; bad frames
  // are counted), and packets as they are (kFrameModemPacket) from an end that sends packets.
  struct Arrival {
    uint8_t flags = 0;
    std::vector<uint8_t> payload;
  };
  std::vector<Arrival> TakeFrames(Seconds now, End at);

  // The next time TakeFrames may yield something or the medium changes; nullopt when idle.
  std::optional<Seconds> NextEvent() const { return medium_.NextEvent(); }

  // Frame statistics of the direction `from` sends (the relay's keys). busy_s is the medium's.
  ChannelStats frame_stats(End from) const;
  // For counts the relay makes itself (frames refused at its input, dropped at its output).
  ChannelStats& mutable_frame_stats(End from) { return frames_[Index(from)]; }
  // The medium's figures of the direction `from` sends, as of `now`, for --stats-json.
  nlohmann::json MediumJson(Seconds now, End from);

  const ModemConfig& modem() const { return medium_.modem(); }
  Medium& medium() { return medium_; }

  // Per message class, of the packets the daemons' transports send (the class is their rank,
  // in each packet's readable header byte; ARQ acknowledgements are "arq_ack", anything the
  // modem cannot read "other").
  struct ClassStats {
    uint64_t packets_offered = 0;
    uint64_t bytes_offered = 0;
    uint64_t packets_lost = 0;       // By the loss model or an outage.
    uint64_t packets_corrupted = 0;  // Arrived with flipped bits.
    uint64_t packets_delivered = 0;  // Arrived intact (first copies).
    uint64_t bytes_delivered = 0;
    std::vector<double> latency_s;  // Offer to arrival of each intact packet.
  };
  static constexpr size_t kClassCount = 7;
  // "command", "ack", "status", "partial_mosaic", "detail_mosaic", "arq_ack", "other".
  static const char* ClassName(size_t index);
  const ClassStats& class_stats(End from, size_t index) const {
    return classes_[Index(from)][index];
  }

 private:
  ModemLink(Medium medium, size_t max_frame_bytes, size_t max_queued_packets);
  static size_t Index(End e) { return static_cast<size_t>(e); }

  Medium medium_;
  size_t max_queued_packets_;
  std::array<ChannelStats, 2> frames_;   // By sending end.
  std::array<FrameStream, 2> decoders_;  // By receiving end.
  std::array<bool, 2> sends_packets_{};  // By sending end: it has offered its own packets.
  std::array<std::array<ClassStats, kClassCount>, 2> classes_;    // By sending end.
  std::array<std::map<uint64_t, uint8_t>, 2> class_of_sequence_;  // Offered, not yet settled.
  void SettleLost(End from);
  nlohmann::json ClassesJson(End from);
};

}  // namespace fls::link_sim
