// One end of the reliable transport that both daemons run under LinkClient (issue 6, items 5-8):
// the outgoing messages, kept in a journal on disk when a state directory is given, sent as
// modem packets through a selective-repeat ARQ, and the incoming ones deduplicated across
// restarts. Pure logic over mission time, like the ARQ it wraps: no sockets, timers or threads.
// LinkClient calls it from its strand and passes `now` (non-decreasing) to every call.
//
// Life of an outgoing message:
//   Send()         journals it (fsync by JournalOptions, before it returns) and, once a modem is
//                  known (SetModem), hands it to the ARQ with its class's rank, value and TTL;
//   NextPacket()   the modem asks for a packet: ACKs owed to the far end and data alternate;
//   OnPacket()     ACKs from the far end confirm messages; the journal records them done;
//   TakeEvents()   what was confirmed or expired (the journal records expiries too).
// After a restart, Open() replays the journal: every message still pending goes out again with
// the same id and what is left of its TTL (time while the process was down does not count).
// New ids start at the wall clock's milliseconds, or above every id the journal has seen if
// that is more, so the far end (which remembers ids across its own restarts) never mistakes a
// new message for an old one, even after this end lost its state. The price: ids are 6-byte
// varints, 4 bytes a packet more than small ids (0.2 % of a 2,048-byte packet). Without a
// state directory nothing is on disk: a restart loses what was queued, but ids never repeat.
//
// Incoming: data packets go to the ARQ receiver, which reassembles and acknowledges; each
// complete message is then checked against the received-ids file (ReceivedIds), so a message
// delivered before a restart of this end, whose ACK was lost, is acknowledged again but not
// delivered twice.
//
// Frame mode (a link without a modem, where frames are not lost): TakeForFrames() hands out the
// pending messages whole, best first, and records them done; OnFrame() takes one from the far
// end.
//
// Security (issue 8; seal.h, docs/security.md): with a key, every packet NextPacket hands out
// and every framed message is sealed (ChaCha20-Poly1305, this end's role choosing the
// direction's key), and only authentic packets that are not replays reach the ARQ: the rest
// are refused and counted (sealer()->stats()). The ARQ works with packets smaller by the
// seal's overhead. The counters and the replay window live in STATE/seal.state.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fls/common/clock.h"
#include "fls/common/link/arq.h"
#include "fls/common/link/key_store.h"
#include "fls/common/link/priority_queue.h"
#include "fls/common/link/queue_journal.h"
#include "fls/common/link/seal.h"
#include "fls/common/status.h"

namespace fls::link {

// The ARQ rank of a message class (kRankCommand .. kRankDetailMosaic).
int ArqRank(MessageClass message_class);

// The largest modem packet a hello may announce. Real acoustic modems carry at most a few kB
// a packet; anything larger is a forged or broken hello, refused before an ARQ is built on it.
inline constexpr size_t kMaxModemPacketBytes = 65536;

struct TransportOptions {
  std::string state_dir;  // "": nothing on disk. Else outgoing.journal and received.ids in it.
  JournalOptions journal;
  std::array<ClassPolicy, kMessageClassCount> policies = DefaultClassPolicies();
  size_t batch_packets = 8;           // ARQ packets per ACK.
  double ack_delay_s = 8.0;           // The receiver's ACK after a silence.
  size_t max_messages = 4096;         // Pending outgoing messages; beyond, Send is Unavailable.
  size_t received_ids_window = 4096;  // Received ids remembered per peer.
  size_t fec_group = 0;  // ARQ: a repair packet per this many fragments of a mosaic (0: none).
  // Authenticated encryption: none without a key. The far end must have the same key and
  // tag_bytes, and the other role.
  std::optional<LinkKey> key;
  Role role = Role::kVehicle;
  size_t tag_bytes = kMaxTagBytes;
};

struct TransportEvent {
  enum class Kind { kConfirmed, kExpired };
  Kind kind = Kind::kConfirmed;
  uint64_t id = 0;
  MessageClass message_class = MessageClass::kStatus;
  size_t bytes = 0;
  double age_s = 0.0;  // From Send (or from before a restart) to this event.
  // kExpired only: the message given up, so that the application can say what it was.
  std::vector<uint8_t> message;
};

struct TransportStats {
  uint64_t messages_queued = 0;               // Accepted by Send.
  uint64_t messages_restored = 0;             // Replayed from the journal at Open.
  uint64_t messages_confirmed = 0;            // The far end has them.
  uint64_t messages_expired = 0;              // Their TTL ran out first.
  uint64_t messages_framed = 0;               // Sent whole in frame mode.
  uint64_t messages_delivered = 0;            // Incoming, handed to the application.
  uint64_t messages_duplicate = 0;            // Incoming, already delivered before a restart.
  uint64_t messages_refused_by_receiver = 0;  // Incoming, not kept by the application.
  uint64_t packets_out = 0;
  uint64_t packets_in = 0;
  uint64_t packets_refused = 0;  // Incoming packets that were not good (checksum, format, seal).
  uint64_t journal_errors = 0;   // Failed journal writes.
  uint64_t messages_not_persisted = 0;  // Queued in memory only: the journal could not record
                                        // them (a full disk); a restart would lose them.
};

class Transport {
 public:
  // Opens the state files (creating the directory) and replays the journal. IoError or
  // Corruption naming the file if they cannot be used; a torn tail is not an error (it is cut
  // off and said in replay_note()).
  static Result<std::unique_ptr<Transport>> Open(TransportOptions options, Seconds now);
  ~Transport();
  Transport(const Transport&) = delete;
  Transport& operator=(const Transport&) = delete;

  // Queues `bytes` as a message of `message_class` (ttl_s: the class's unless set) and returns
  // its id. InvalidArgument for empty bytes or a bad TTL; Unavailable when max_messages are
  // pending. If the journal cannot record it (a full disk), it is queued in memory all the
  // same (degraded: counted in messages_not_persisted, the reason in last_journal_error()).
  Result<uint64_t> Send(Seconds now, MessageClass message_class, std::vector<uint8_t> bytes,
                        std::optional<double> ttl_s = std::nullopt);

  // The modem's packet size, from its hello. The first call (or a new size) builds the ARQ and
  // hands it every pending message; the same size again keeps the ARQ and its progress.
  // InvalidArgument if the packets are too small for the transport (under min_packet_bytes())
  // or larger than kMaxModemPacketBytes; the transport is then as it was.
  Status SetModem(Seconds now, size_t packet_bytes);
  // The smallest modem packet that carries the ARQ with this end's seal (its tag and counter).
  size_t min_packet_bytes() const;
  bool has_modem() const { return sender_ != nullptr; }
  size_t packet_bytes() const { return packet_bytes_; }

  // A packet from the far end (ACK or data). Bad ones are counted and refused with the reason
  // (Corruption; IoError if the replay window could not be persisted).
  Status OnPacket(Seconds now, std::span<const uint8_t> bytes);
  // Frame mode: a whole message from the far end, delivered through TakeDelivered (with id 0)
  // once it is opened. Without a key it is delivered as it is.
  Status OnFrame(Seconds now, std::vector<uint8_t> bytes);
  // The next packet for the modem, or nullopt. Needs SetModem.
  std::optional<std::vector<uint8_t>> NextPacket(Seconds now);
  // When NextPacket or the expiry of a TTL next needs a call without other input.
  std::optional<Seconds> NextTimer(Seconds now) const;

  // Incoming messages (the far end's id, when complete, bytes), each once across restarts, in
  // completion order; each is recorded as received as it is handed out.
  std::vector<DeliveredMessage> TakeDelivered();
  // As TakeDelivered, but each message's id is recorded as received only if `keep` returns true
  // for it (the application stored it). One it returns false for (its store failed) is not
  // acknowledged over a modem, and the far end sends it again; a whole frame (id 0) has no
  // acknowledgement to hold back. Those are counted in messages_refused_by_receiver. Call it
  // before NextPacket, so that no ACK for a message goes before its fate is known.
  void Deliver(const std::function<bool(DeliveredMessage&)>& keep);
  // Confirmations and expiries since the last call.
  std::vector<TransportEvent> TakeEvents(Seconds now);

  // Frame mode: every pending message, best first (rank, then value × age / ttl), recorded done.
  std::vector<std::vector<uint8_t>> TakeForFrames(Seconds now);

  // Pending outgoing messages and their bytes (not yet confirmed or expired).
  size_t pending_messages() const { return pending_.size(); }
  size_t pending_bytes() const { return pending_bytes_; }
  const TransportStats& stats() const { return stats_; }
  const ArqSender* sender() const { return sender_.get(); }
  const ArqReceiver* receiver() const { return receiver_.get(); }
  const Sealer* sealer() const { return sealer_.get(); }  // Null without a key.
  // What Open() found in the journal, for the log ("" when it was clean or absent).
  const std::string& replay_note() const { return replay_note_; }
  // The last journal write that failed ("" if none).
  const std::string& last_journal_error() const { return last_journal_error_; }

 private:
  struct Pending {
    MessageClass message_class;
    std::vector<uint8_t> bytes;
    Seconds queued_at;  // In this process's time base (earlier than 0 for a restored one).
    double ttl_s;
    uint64_t order;  // Send order, for ties.
  };

  explicit Transport(TransportOptions options);
  ArqSenderConfig SenderConfigFor(size_t arq_bytes) const;
  ArqReceiverConfig ReceiverConfigFor(size_t arq_bytes) const;
  Status HandToArq(Seconds now, uint64_t id, const Pending& p);
  void Accepted(const DeliveredMessage& message);
  void Refused(const DeliveredMessage& message);
  void Finish(Seconds now, uint64_t id, TransportEvent::Kind kind);
  void ExpireWithoutArq(Seconds now);
  Seconds JournalTime(Seconds now) const { return now + Seconds(journal_offset_s_); }

  TransportOptions options_;
  std::unique_ptr<QueueJournal> journal_;  // Null without a state dir.
  std::unique_ptr<ReceivedIds> received_;  // Null without a state dir.
  std::unique_ptr<ArqSender> sender_;      // Null until SetModem.
  std::unique_ptr<ArqReceiver> receiver_;
  std::unique_ptr<SealStateFile> seal_file_;  // Null without a key or a state dir.
  std::unique_ptr<Sealer> sealer_;            // Null without a key.
  size_t packet_bytes_ = 0;                   // The modem's.
  size_t arq_packet_bytes_ = 0;               // The ARQ's: the modem's less the seal's overhead.
  bool ack_turn_ = true;
  std::map<uint64_t, Pending> pending_;
  size_t pending_bytes_ = 0;
  uint64_t next_id_ = 1;
  uint64_t next_order_ = 0;
  // Journal time = process time + this: the journal's clock continues from its last record
  // across restarts, so ages computed from it leave out the time the process was down.
  double journal_offset_s_ = 0.0;
  std::vector<DeliveredMessage> delivered_;
  std::vector<TransportEvent> events_;
  TransportStats stats_;
  std::string replay_note_;
  std::string last_journal_error_;
};

}  // namespace fls::link
