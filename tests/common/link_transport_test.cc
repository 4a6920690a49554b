// link::Transport, the daemons' end of the reliable link (issue 6, items 5-8): two ends over the
// simulated acoustic medium in virtual time, with losses, restarts from the state directory, and
// the priority rules. Every expectation is checked against what was sent.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <random>
#include <vector>

#include "fls/common/crc32c.h"
#include "fls/common/link/packet.h"
#include "fls/common/link/transport.h"
#include "fls/link_sim/medium.h"
#include "fls/testing/test_support.h"

namespace fls::link {
namespace {

using link_sim::End;
using link_sim::ImpairmentConfig;
using link_sim::Medium;

std::vector<uint8_t> Bytes(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<uint8_t> out(n);
  for (auto& b : out) b = static_cast<uint8_t>(rng());
  return out;
}

TransportOptions Options(const std::string& state_dir = "") {
  TransportOptions o;
  o.state_dir = state_dir;
  return o;
}

LinkKey KeyOf(uint8_t seed) {
  LinkKey k{};
  for (size_t i = 0; i < k.size(); ++i) k[i] = static_cast<uint8_t>(seed + 7 * i);
  return k;
}

// A sealed end: the subsea one is the vehicle, the topside one the vessel.
TransportOptions Sealed(End e, const std::string& state_dir = "", uint8_t key_seed = 1) {
  TransportOptions o = Options(state_dir);
  o.key = KeyOf(key_seed);
  o.role = e == End::kSubsea ? Role::kVehicle : Role::kVessel;
  return o;
}

bool Contains(const std::vector<uint8_t>& hay, const std::vector<uint8_t>& needle) {
  return std::search(hay.begin(), hay.end(), needle.begin(), needle.end()) != hay.end();
}

// Two transports over one Medium, driven in virtual time as fls-link-sim drives the daemons:
// an end hands the modem a packet only when the modem's queue is empty. An end that is down
// (nullptr) loses what arrives for it.
class TwoEnds {
 public:
  explicit TwoEnds(ImpairmentConfig impairments = {}, uint64_t seed = 1)
      : medium_(std::move(Medium::Create(*link_sim::ModemPreset("clean-5400"), impairments, seed))
                    .value()) {}

  void Open(End e, TransportOptions options) {
    auto t = Transport::Open(std::move(options), now_);
    ASSERT_TRUE(t.ok()) << t.status().ToString();
    end(e) = std::move(t).value();
    ASSERT_TRUE(end(e)->SetModem(now_, medium_.modem().packet_bytes).ok());
  }
  void Crash(End e) { end(e).reset(); }  // No clean shutdown: what is on disk is what is left.

  std::unique_ptr<Transport>& end(End e) { return ends_[static_cast<size_t>(e)]; }
  std::vector<DeliveredMessage>& got(End e) { return got_[static_cast<size_t>(e)]; }
  std::vector<TransportEvent>& events(End e) { return events_[static_cast<size_t>(e)]; }
  // Every packet end `e` put on the air, as an eavesdropper hears it.
  std::vector<std::vector<uint8_t>>& on_air(End e) { return on_air_[static_cast<size_t>(e)]; }
  Seconds now() const { return now_; }
  // An attacker's packet straight to end `to`; what it delivers is collected as usual.
  Status Inject(End to, const std::vector<uint8_t>& bytes) {
    Status s = end(to)->OnPacket(now_, bytes);
    for (auto& d : end(to)->TakeDelivered()) got(to).push_back(std::move(d));
    return s;
  }

  // Runs until `done` or `limit_s` of mission time from now; true if `done`.
  bool RunUntil(const std::function<bool()>& done, double limit_s) {
    const Seconds limit = now_ + Seconds(limit_s);
    while (now_ <= limit) {
      for (End e : {End::kSubsea, End::kTopside}) {
        auto arrived = medium_.TakeArrived(now_, e);
        if (!end(e)) continue;
        for (auto& p : arrived) (void)end(e)->OnPacket(now_, p.bytes);
        if (auto& keep = keep_[static_cast<size_t>(e)]) {
          end(e)->Deliver([&](DeliveredMessage& d) {
            if (!keep(d)) return false;
            got(e).push_back(std::move(d));
            return true;
          });
        } else {
          for (auto& d : end(e)->TakeDelivered()) got(e).push_back(std::move(d));
        }
        for (auto& ev : end(e)->TakeEvents(now_)) events(e).push_back(ev);
      }
      if (done()) return true;
      std::optional<Seconds> wake = medium_.NextEvent();
      auto take = [&wake](std::optional<Seconds> t) {
        if (t && (!wake || *t < *wake)) wake = t;
      };
      for (End e : {End::kSubsea, End::kTopside}) {
        if (!end(e) || medium_.queued(e) != 0) continue;
        if (auto p = end(e)->NextPacket(now_)) {
          on_air(e).push_back(*p);
          EXPECT_LE(p->size(), medium_.modem().packet_bytes);
          (void)medium_.Offer(now_, e, std::move(*p));
          take(now_);
        }
        take(end(e)->NextTimer(now_));
      }
      wake = wake ? std::max(*wake, now_) : limit + Seconds(1);
      // Time must move on, or a timer due now with nothing to send would spin.
      if (*wake == now_ && medium_.queued(End::kSubsea) + medium_.queued(End::kTopside) == 0) {
        wake = now_ + Seconds(0.01);
      }
      now_ = *wake;
    }
    return done();
  }

  // End `e`'s application keeps a delivered message only if `keep` says so (its store can
  // fail); unset, it keeps every one.
  void SetKeep(End e, std::function<bool(const DeliveredMessage&)> keep) {
    keep_[static_cast<size_t>(e)] = std::move(keep);
  }

  // Moves time on (the daemon being down, say) with the medium still running.
  void Wait(double s) {
    now_ += Seconds(s);
    for (End e : {End::kSubsea, End::kTopside}) (void)medium_.TakeArrived(now_, e);
  }

 private:
  Medium medium_;
  std::array<std::unique_ptr<Transport>, 2> ends_;
  std::array<std::vector<DeliveredMessage>, 2> got_;
  std::array<std::vector<TransportEvent>, 2> events_;
  std::array<std::vector<std::vector<uint8_t>>, 2> on_air_;
  std::array<std::function<bool(const DeliveredMessage&)>, 2> keep_;
  Seconds now_{0};
};

std::map<uint64_t, std::vector<uint8_t>> ById(const std::vector<DeliveredMessage>& got) {
  std::map<uint64_t, std::vector<uint8_t>> out;
  for (const auto& d : got) out[d.id] = d.bytes;
  return out;
}

TEST(Transport, DeliversEveryMessageExactlyOnceThroughLossCorruptionDuplicatesAndReordering) {
  ImpairmentConfig imp;
  imp.loss = link_sim::IidLoss{.loss_probability = 0.2};
  imp.corruption_probability = 0.05;
  imp.duplicate_probability = 0.05;
  imp.reorder_probability = 0.05;
  imp.reorder_delay_s = 4.0;
  TwoEnds link(imp, 7);
  link.Open(End::kSubsea, Options());
  link.Open(End::kTopside, Options());
  std::map<uint64_t, std::vector<uint8_t>> up, down;
  for (uint32_t i = 0; i < 6; ++i) {
    auto bytes = Bytes(i % 2 == 0 ? 30000 : 150, i);
    auto id = link.end(End::kSubsea)
                  ->Send(link.now(),
                         i % 2 == 0 ? MessageClass::kPartialMosaic : MessageClass::kStatus, bytes);
    ASSERT_TRUE(id.ok());
    up[*id] = bytes;
  }
  for (uint32_t i = 0; i < 3; ++i) {
    auto bytes = Bytes(40, 100 + i);
    auto id = link.end(End::kTopside)->Send(link.now(), MessageClass::kCommand, bytes);
    ASSERT_TRUE(id.ok());
    down[*id] = bytes;
  }
  ASSERT_TRUE(link.RunUntil(
      [&] {
        return link.end(End::kSubsea)->pending_messages() == 0 &&
               link.end(End::kTopside)->pending_messages() == 0;
      },
      3600));
  EXPECT_EQ(link.got(End::kTopside).size(), up.size());  // Each once.
  EXPECT_EQ(ById(link.got(End::kTopside)), up);
  EXPECT_EQ(link.got(End::kSubsea).size(), down.size());
  EXPECT_EQ(ById(link.got(End::kSubsea)), down);
  for (End e : {End::kSubsea, End::kTopside}) {
    for (const auto& ev : link.events(e)) EXPECT_EQ(ev.kind, TransportEvent::Kind::kConfirmed);
  }
  // The corrupted packets were refused by their checksum, not delivered.
  EXPECT_GT(link.end(End::kTopside)->receiver()->stats().packets_refused +
                link.end(End::kSubsea)->stats().packets_refused,
            0u);
}

TEST(Transport, AMessageTheReceiverCouldNotKeepIsNotAcknowledgedAndComesAgainUntilKept) {
  const std::string dir = test::TempDir("transport_refuse");
  TwoEnds link;
  link.Open(End::kSubsea, Options(dir + "/subsea"));
  link.Open(End::kTopside, Options(dir + "/topside"));
  int refusals = 0;
  link.SetKeep(End::kTopside, [&](const DeliveredMessage&) { return ++refusals > 2; });
  const auto bytes = Bytes(3000, 5);  // Several fragments.
  auto id = link.end(End::kSubsea)->Send(link.now(), MessageClass::kPartialMosaic, bytes);
  ASSERT_TRUE(id.ok());
  ASSERT_TRUE(link.RunUntil([&] { return link.end(End::kSubsea)->pending_messages() == 0; }, 900));
  // Kept on the third delivery, once: the sender was told of it only then.
  ASSERT_EQ(link.got(End::kTopside).size(), 1u);
  EXPECT_EQ(link.got(End::kTopside)[0].bytes, bytes);
  EXPECT_EQ(link.end(End::kTopside)->stats().messages_refused_by_receiver, 2u);
  ASSERT_FALSE(link.events(End::kSubsea).empty());
  EXPECT_EQ(link.events(End::kSubsea).back().kind, TransportEvent::Kind::kConfirmed);
  EXPECT_EQ(link.events(End::kSubsea).back().id, *id);
}

TEST(Transport, ASenderKilledMidTransferResendsWhatWasQueuedAfterItsRestart) {
  const std::string dir = test::TempDir("transport_sender_restart");
  const std::string& state = dir;
  TwoEnds link;
  link.Open(End::kSubsea, Options(state));
  link.Open(End::kTopside, Options());
  std::map<uint64_t, std::vector<uint8_t>> sent;
  for (uint32_t i = 0; i < 3; ++i) {
    auto bytes = Bytes(40000, i);  // ~20 packets each: about 80 s of link time.
    auto id = link.end(End::kSubsea)->Send(link.now(), MessageClass::kPartialMosaic, bytes);
    ASSERT_TRUE(id.ok());
    sent[*id] = bytes;
  }
  // The first mosaic is in; the second is on its way.
  ASSERT_TRUE(link.RunUntil([&] { return link.got(End::kTopside).size() == 1; }, 600));
  link.RunUntil([] { return false; }, 20);
  ASSERT_EQ(link.got(End::kTopside).size(), 1u);
  link.Crash(End::kSubsea);
  link.Wait(30);

  link.Open(End::kSubsea, Options(state));
  EXPECT_EQ(link.end(End::kSubsea)->stats().messages_restored, 2u);
  auto later = link.end(End::kSubsea)->Send(link.now(), MessageClass::kStatus, Bytes(100, 9));
  ASSERT_TRUE(later.ok());
  EXPECT_GT(*later, sent.rbegin()->first);  // New ids continue above every one used.
  sent[*later] = Bytes(100, 9);
  ASSERT_TRUE(link.RunUntil([&] { return link.end(End::kSubsea)->pending_messages() == 0; }, 1200));
  EXPECT_EQ(link.got(End::kTopside).size(), sent.size());  // None twice.
  EXPECT_EQ(ById(link.got(End::kTopside)), sent);

  // Everything confirmed: a third start has nothing to send.
  link.Crash(End::kSubsea);
  link.Open(End::kSubsea, Options(state));
  EXPECT_EQ(link.end(End::kSubsea)->stats().messages_restored, 0u);
}

TEST(Transport, AReceiverRestartedAfterDeliveringDoesNotDeliverTheResendAgain) {
  const std::string dir = test::TempDir("transport_receiver_restart");
  TwoEnds link;
  link.Open(End::kSubsea, Options());
  link.Open(End::kTopside, Options(dir));
  const auto bytes = Bytes(3000, 1);
  ASSERT_TRUE(link.end(End::kSubsea)->Send(link.now(), MessageClass::kPartialMosaic, bytes).ok());
  // Delivered; the receiver dies before its ACK goes out.
  ASSERT_TRUE(link.RunUntil([&] { return link.got(End::kTopside).size() == 1; }, 120));
  link.Crash(End::kTopside);
  link.Wait(1);
  link.Open(End::kTopside, Options(dir));
  // The sender's timeout resends it; the new receiver acknowledges it and drops it as seen.
  ASSERT_TRUE(link.RunUntil([&] { return link.end(End::kSubsea)->pending_messages() == 0; }, 600));
  EXPECT_EQ(link.got(End::kTopside).size(), 1u);
  EXPECT_EQ(link.end(End::kTopside)->stats().messages_duplicate, 1u);
  ASSERT_EQ(link.events(End::kSubsea).size(), 1u);
  EXPECT_EQ(link.events(End::kSubsea)[0].kind, TransportEvent::Kind::kConfirmed);
}

TEST(Transport, AReceiverRestartMidMessageStillCompletesIt) {
  TwoEnds link;
  link.Open(End::kSubsea, Options());
  link.Open(End::kTopside, Options());
  const auto bytes = Bytes(60000, 3);  // ~30 packets: several batches.
  ASSERT_TRUE(link.end(End::kSubsea)->Send(link.now(), MessageClass::kPartialMosaic, bytes).ok());
  // After the first batch's ACK, the receiver loses what it had reassembled.
  ASSERT_TRUE(link.RunUntil(
      [&] { return link.end(End::kSubsea)->sender()->stats().acks_received >= 1; }, 120));
  link.Crash(End::kTopside);
  link.Open(End::kTopside, Options());
  ASSERT_TRUE(link.RunUntil([&] { return link.got(End::kTopside).size() == 1; }, 1200));
  EXPECT_EQ(link.got(End::kTopside)[0].bytes, bytes);
  EXPECT_GT(link.end(End::kSubsea)->sender()->stats().fragments_unacked, 0u);
}

TEST(Transport, WhatIsLeftOfATtlAfterARestartLeavesOutTheTimeDown) {
  const std::string dir = test::TempDir("transport_ttl");
  const std::string& state = dir;
  {
    auto t = Transport::Open(Options(state), Seconds(0));
    ASSERT_TRUE(t.ok());
    ASSERT_TRUE((*t)->Send(Seconds(0), MessageClass::kStatus, Bytes(50, 1), 100.0).ok());
    // Another record at 40 s: the journal's clock stands at 40 s when the process dies.
    ASSERT_TRUE((*t)->Send(Seconds(40), MessageClass::kStatus, Bytes(50, 2), 1000.0).ok());
  }
  // A new process, whose clock starts again at 0, an hour later.
  auto t = Transport::Open(Options(state), Seconds(0));
  ASSERT_TRUE(t.ok());
  EXPECT_EQ((*t)->pending_messages(), 2u);
  EXPECT_TRUE((*t)->TakeEvents(Seconds(59.9)).empty());
  const auto events = (*t)->TakeEvents(Seconds(60.0));
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, TransportEvent::Kind::kExpired);
  EXPECT_NEAR(events[0].age_s, 100.0, 1e-9);
  EXPECT_EQ((*t)->pending_messages(), 1u);
}

TEST(Transport, FrameModeHandsOutTheBestMessageFirstAndForgetsThem) {
  const std::string dir = test::TempDir("transport_frames");
  auto t = Transport::Open(Options(dir), Seconds(0));
  ASSERT_TRUE(t.ok());
  Transport& tr = **t;
  ASSERT_TRUE(tr.Send(Seconds(0), MessageClass::kPartialMosaic, {3}).ok());
  ASSERT_TRUE(tr.Send(Seconds(0), MessageClass::kStatus, {2}).ok());
  ASSERT_TRUE(tr.Send(Seconds(1), MessageClass::kCommand, {1}).ok());
  ASSERT_TRUE(tr.SetModem(Seconds(1), 0).ok());
  const auto out = tr.TakeForFrames(Seconds(1));
  ASSERT_EQ(out.size(), 3u);
  EXPECT_EQ(out[0], std::vector<uint8_t>{1});
  EXPECT_EQ(out[1], std::vector<uint8_t>{2});
  EXPECT_EQ(out[2], std::vector<uint8_t>{3});
  EXPECT_EQ(tr.pending_messages(), 0u);
  t->reset();
  auto again = Transport::Open(Options(dir), Seconds(0));
  ASSERT_TRUE(again.ok());
  EXPECT_EQ((*again)->pending_messages(), 0u);
}

TEST(Transport, RefusesWhatItCannotCarryAndNamesTheStateFileItCannotUse) {
  const std::string dir = test::TempDir("transport_errors");
  auto t = Transport::Open(Options(), Seconds(0));
  ASSERT_TRUE(t.ok());
  EXPECT_EQ((*t)->Send(Seconds(0), MessageClass::kStatus, {}).status().code(),
            Status::Code::kInvalidArgument);
  EXPECT_EQ((*t)->Send(Seconds(0), MessageClass::kStatus, {1}, -1.0).status().code(),
            Status::Code::kInvalidArgument);
  ASSERT_TRUE((*t)->SetModem(Seconds(0), 32).ok());  // An 80 bps FSK modem.
  auto big = (*t)->Send(Seconds(0), MessageClass::kPartialMosaic, Bytes(100000, 1));
  ASSERT_FALSE(big.ok());
  EXPECT_NE(big.status().message().find("32-byte"), std::string::npos) << big.status().message();
  EXPECT_EQ((*t)->pending_messages(), 0u);

  const std::string file = dir + "/not_a_dir";
  std::ofstream(file) << "x";
  auto bad = Transport::Open(Options(file), Seconds(0));
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("not_a_dir"), std::string::npos) << bad.status().message();
}

TEST(Transport, RefusesAModemWhosePacketsCannotCarryTheTagAndNamesBothSizes) {
  // The 80 bps FSK modem's 32-byte packets: the 8-byte tag fits, the full 16-byte one does not.
  TransportOptions full = Sealed(End::kSubsea);
  full.tag_bytes = 16;
  auto t = Transport::Open(full, Seconds(0)).value();
  ASSERT_TRUE(t->Send(Seconds(0), MessageClass::kPartialMosaic, Bytes(500, 3)).ok());
  EXPECT_GT(t->min_packet_bytes(), 32u);
  const Status s = t->SetModem(Seconds(0), 32);
  ASSERT_EQ(s.code(), Status::Code::kInvalidArgument);
  EXPECT_NE(s.message().find("32-byte"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("16-byte tags"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find(std::to_string(t->min_packet_bytes())), std::string::npos)
      << s.message();
  // Nothing was built on it, and the message still waits: nothing handed out, nothing lost.
  EXPECT_FALSE(t->has_modem());
  EXPECT_EQ(t->pending_messages(), 1u);
  EXPECT_TRUE(t->TakeEvents(Seconds(1)).empty());

  TransportOptions short_tag = Sealed(End::kSubsea);
  short_tag.tag_bytes = 8;
  auto t8 = Transport::Open(short_tag, Seconds(0)).value();
  EXPECT_LE(t8->min_packet_bytes(), 32u);
  EXPECT_TRUE(t8->SetModem(Seconds(0), 32).ok());
}

TEST(Transport, RefusesAForgedHellosPacketSizesAndKeepsTheModemItHad) {
  auto t = Transport::Open(Options(), Seconds(0)).value();
  ASSERT_TRUE(t->SetModem(Seconds(0), 2048).ok());
  for (size_t forged : {size_t{1}, size_t{8}, kMaxModemPacketBytes + 1, size_t{4294967295u}}) {
    const Status s = t->SetModem(Seconds(0), forged);
    EXPECT_EQ(s.code(), Status::Code::kInvalidArgument) << forged;
    EXPECT_NE(s.message().find(std::to_string(forged) + "-byte"), std::string::npos) << s.message();
    EXPECT_EQ(t->packet_bytes(), 2048u) << "a refused hello changed the modem";
  }
  EXPECT_TRUE(t->SetModem(Seconds(0), kMaxModemPacketBytes).ok());
}

TEST(Transport, AnExpiryCarriesTheMessageGivenUp) {
  auto t = Transport::Open(Options(), Seconds(0)).value();
  const std::vector<uint8_t> partial = Bytes(300, 9);
  auto id = t->Send(Seconds(0), MessageClass::kPartialMosaic, partial, 10.0);
  ASSERT_TRUE(id.ok());
  ASSERT_TRUE(t->Send(Seconds(0), MessageClass::kStatus, Bytes(20, 1), 100.0).ok());
  // No modem ever came: the TTL runs out all the same, and the event says what it was.
  const std::vector<TransportEvent> events = t->TakeEvents(Seconds(11));
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, TransportEvent::Kind::kExpired);
  EXPECT_EQ(events[0].id, *id);
  EXPECT_EQ(events[0].message, partial);
  EXPECT_EQ(t->stats().messages_expired, 1u);
}

// ---------------------------------------------------------------------------------------------
// The ARQ sender's order and repair rules that the transport relies on.

ArqSenderConfig Sender() {
  return ArqSenderConfig{.packet_bytes = 2048,
                         .batch_packets = 1,
                         .initial_rto_s = 30.0,
                         .min_rto_s = 4.0,
                         .max_rto_s = 600.0,
                         .clock_granularity_s = 0.1,
                         .max_backoff = 4.0,
                         .max_messages = 16,
                         .fec_group = 0,
                         .fec_min_rank = kRankPartialMosaic};
}

uint64_t IdOf(const std::vector<uint8_t>& packet) {
  auto p = DecodePacket(packet);
  EXPECT_TRUE(p.ok());
  return std::get<DataPacket>(*p).message_id;
}

TEST(ArqSender, WithinARankAgeOverTtlTimesValueDecidesWhoGoesFirst) {
  ArqSender sender(Sender());
  // Same rank: an old message with a long TTL, then a young one with a short TTL.
  ASSERT_TRUE(sender.Send(Seconds(0), 1, Bytes(100, 1), 1000.0, kRankStatus).ok());
  ASSERT_TRUE(sender.Send(Seconds(10), 2, Bytes(100, 2), 20.0, kRankStatus).ok());
  // At 20 s: 1 has 20/1000 = 0.02, 2 has 10/20 = 0.5: the young, short-lived one first.
  EXPECT_EQ(IdOf(*sender.NextPacket(Seconds(20))), 2u);
  // A higher value climbs faster at equal TTLs.
  ArqSender valued(Sender());
  ASSERT_TRUE(valued.Send(Seconds(0), 1, Bytes(100, 1), 100.0, kRankStatus, 1.0).ok());
  ASSERT_TRUE(valued.Send(Seconds(5), 2, Bytes(100, 2), 100.0, kRankStatus, 5.0).ok());
  EXPECT_EQ(IdOf(*valued.NextPacket(Seconds(10))), 2u);  // 0.1 against 0.25.
  // Equal value and TTL: acceptance order. A better rank beats any priority.
  ArqSender fifo(Sender());
  ASSERT_TRUE(fifo.Send(Seconds(0), 1, Bytes(100, 1), 100.0, kRankPartialMosaic).ok());
  ASSERT_TRUE(fifo.Send(Seconds(1), 2, Bytes(100, 2), 100.0, kRankPartialMosaic).ok());
  ASSERT_TRUE(fifo.Send(Seconds(2), 3, Bytes(100, 3), 1e6, kRankCommand).ok());
  EXPECT_EQ(IdOf(*fifo.NextPacket(Seconds(50))), 3u);
  EXPECT_EQ(fifo.Send(Seconds(0), 4, Bytes(1, 1), 10.0, kRankStatus, 0.0).code(),
            Status::Code::kInvalidArgument);
}

TEST(ArqSender, AFragmentALaterAckNoLongerListsIsSentAgain) {
  ArqSenderConfig config = Sender();
  config.batch_packets = 2;
  ArqSender sender(config);
  ASSERT_TRUE(sender.Send(Seconds(0), 7, Bytes(3000, 1), 600.0).ok());  // 2 fragments.
  ASSERT_TRUE(sender.NextPacket(Seconds(0)).has_value());
  auto poll = sender.NextPacket(Seconds(0));
  ASSERT_TRUE(poll.has_value());
  const uint32_t poll_id = std::get<DataPacket>(*DecodePacket(*poll)).poll_id;
  // The receiver had fragment 0 ...
  auto ack = [&](uint32_t echo, std::vector<bool> received) {
    return EncodePacket(
        AckPacket{.echo_poll_id = echo,
                  .hold_ms = 0,
                  .more = false,
                  .entries = {AckEntry{.message_id = 7, .complete = false, .received = received}}});
  };
  ASSERT_TRUE(sender.OnPacket(Seconds(3), ack(poll_id, {true, false})).ok());
  auto resend = sender.NextPacket(Seconds(3));
  ASSERT_TRUE(resend.has_value());
  EXPECT_EQ(std::get<DataPacket>(*DecodePacket(*resend)).fragment_index, 1u);
  const uint32_t poll2 = std::get<DataPacket>(*DecodePacket(*resend)).poll_id;
  // ... then restarted: it has only fragment 1, and fragment 0 goes again.
  ASSERT_TRUE(sender.OnPacket(Seconds(6), ack(poll2, {false, true})).ok());
  EXPECT_EQ(sender.stats().fragments_unacked, 1u);
  auto again = sender.NextPacket(Seconds(6));
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(std::get<DataPacket>(*DecodePacket(*again)).fragment_index, 0u);
}

// ---------------------------------------------------------------------------------------------
// Erasure coding (issue 6, item 10): repair packets rebuild a lost fragment without a resend.

TEST(RepairPacket, RoundTripsAndRefusesAGroupOutsideItsMessage) {
  const RepairPacket r{.message_id = 1795000000000,
                       .first_index = 8,
                       .group_size = 3,
                       .fragment_count = 11,
                       .last_bytes = 17,
                       .poll_id = 5,
                       .payload = Bytes(2000, 4)};
  auto decoded = DecodePacket(EncodePacket(r));
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  const auto& got = std::get<RepairPacket>(*decoded);
  EXPECT_EQ(got.message_id, r.message_id);
  EXPECT_EQ(got.first_index, 8u);
  EXPECT_EQ(got.group_size, 3u);
  EXPECT_EQ(got.fragment_count, 11u);
  EXPECT_EQ(got.last_bytes, 17u);
  EXPECT_EQ(got.poll_id, 5u);
  EXPECT_EQ(got.payload, r.payload);
  // The rank rides in byte 0's spare bits of data and repair packets, for the modem to read.
  RepairPacket ranked = r;
  ranked.rank = kRankDetailMosaic;
  EXPECT_EQ(EncodePacket(ranked).size(), EncodePacket(r).size());
  auto ranked_back = DecodePacket(EncodePacket(ranked));
  ASSERT_TRUE(ranked_back.ok());
  EXPECT_EQ(std::get<RepairPacket>(*ranked_back).rank, kRankDetailMosaic);
  // The modem and the router read the same from byte 0 alone.
  const auto peek = PeekPacketHeader(EncodePacket(ranked));
  ASSERT_TRUE(peek.has_value());
  EXPECT_EQ(peek->kind, PacketHeader::Kind::kRepair);
  EXPECT_EQ(peek->rank, kRankDetailMosaic);
  const auto ack = PeekPacketHeader(
      EncodePacket(AckPacket{.echo_poll_id = 0, .hold_ms = 0, .more = false, .entries = {}}));
  ASSERT_TRUE(ack.has_value());
  EXPECT_EQ(ack->kind, PacketHeader::Kind::kAck);
  EXPECT_FALSE(PeekPacketHeader(std::vector<uint8_t>{0x40, 1}).has_value());  // Too short.
  EXPECT_FALSE(PeekPacketHeader(std::vector<uint8_t>(8, 0xC0)).has_value());  // Version 3.
  const auto sealed = PeekPacketHeader(std::vector<uint8_t>(8, 0xA4));        // Version 2: sealed.
  ASSERT_TRUE(sealed.has_value());
  EXPECT_TRUE(sealed->sealed);
  EXPECT_EQ(sealed->kind, PacketHeader::Kind::kRepair);
  // A repair's header is at most kRepairExtraBytes longer than its group's last data packet.
  const DataPacket last{.message_id = r.message_id,
                        .fragment_index = 10,
                        .fragment_count = 11,
                        .poll_id = 5,
                        .payload = r.payload};
  EXPECT_LE(EncodePacket(r).size(), EncodePacket(last).size() + kRepairExtraBytes);
  // A group [9, 12) of an 11-fragment message, built by hand (EncodePacket asserts validity).
  std::vector<uint8_t> body = {static_cast<uint8_t>(kPacketVersion << 6 | 2 << 4), 1, 9, 3, 11, 0};
  const uint32_t crc = Crc32c(body);
  for (int i = 0; i < 4; ++i) body.push_back(static_cast<uint8_t>(crc >> (8 * i)));
  auto refused = DecodePacket(body);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("not within"), std::string::npos)
      << refused.status().message();
}

TEST(ArqFec, ALostFragmentIsRebuiltFromTheRepairWithoutAResend) {
  ArqSenderConfig config = Sender();
  config.batch_packets = 8;
  config.fec_group = 4;
  ArqSender sender(config);
  ArqReceiver receiver(ArqReceiverConfig{.packet_bytes = 2048,
                                         .ack_delay_s = 8.0,
                                         .dedup_window = 64,
                                         .reassembly = ReassemblerConfig{}});
  // 5 fragments (groups [0, 4) and [4, 5)), the last one short.
  const auto message = Bytes(4 * 2030 + 100, 11);
  ASSERT_TRUE(sender.Send(Seconds(0), 1, message, 600.0, kRankPartialMosaic).ok());
  std::vector<std::vector<uint8_t>> batch;
  while (auto p = sender.NextPacket(Seconds(0))) batch.push_back(*p);
  ASSERT_EQ(batch.size(), 7u);  // 4 data, a repair, 1 data, its repair (polling).
  EXPECT_EQ(sender.stats().repair_packets_sent, 2u);
  for (const auto& p : batch) EXPECT_LE(p.size(), 2048u);
  // Fragment 2 and the short last fragment (rebuilt from a group of one) are lost.
  for (size_t i = 0; i < batch.size(); ++i) {
    auto d = DecodePacket(batch[i]);
    ASSERT_TRUE(d.ok());
    if (const auto* data = std::get_if<DataPacket>(&*d)) {
      if (data->fragment_index == 2 || data->fragment_index == 4) continue;
    }
    ASSERT_TRUE(receiver.OnPacket(Seconds(1), batch[i]).ok());
  }
  const auto delivered = receiver.TakeDelivered();
  ASSERT_EQ(delivered.size(), 1u);
  EXPECT_EQ(delivered[0].bytes, message);  // Byte for byte, the short fragment's length too.
  EXPECT_EQ(receiver.stats().fragments_repaired, 2u);
  auto ack = receiver.NextPacket(Seconds(1));
  ASSERT_TRUE(ack.has_value());
  ASSERT_TRUE(sender.OnPacket(Seconds(2), *ack).ok());
  EXPECT_EQ(sender.pending_messages(), 0u);
  EXPECT_EQ(sender.stats().fragments_retransmitted, 0u);
}

TEST(ArqFec, CommandsGetNoRepairsAndTwoLossesInAGroupFallBackToTheArq) {
  TransportOptions o = Options();
  o.fec_group = 4;
  ImpairmentConfig imp;
  imp.loss = link_sim::IidLoss{.loss_probability = 0.3};
  TwoEnds link(imp, 5);
  link.Open(End::kSubsea, o);
  link.Open(End::kTopside, o);
  std::map<uint64_t, std::vector<uint8_t>> up, down;
  for (uint32_t i = 0; i < 4; ++i) {
    auto bytes = Bytes(20000 + 777 * i, 20 + i);
    auto id = link.end(End::kSubsea)->Send(link.now(), MessageClass::kPartialMosaic, bytes);
    ASSERT_TRUE(id.ok());
    up[*id] = bytes;
  }
  auto cmd = Bytes(3000, 99);  // Two fragments, but a command: no repairs.
  auto id = link.end(End::kTopside)->Send(link.now(), MessageClass::kCommand, cmd);
  ASSERT_TRUE(id.ok());
  down[*id] = cmd;
  ASSERT_TRUE(link.RunUntil(
      [&] {
        return link.end(End::kSubsea)->pending_messages() == 0 &&
               link.end(End::kTopside)->pending_messages() == 0;
      },
      7200));
  EXPECT_EQ(ById(link.got(End::kTopside)), up);
  EXPECT_EQ(link.got(End::kTopside).size(), up.size());
  EXPECT_EQ(ById(link.got(End::kSubsea)), down);
  EXPECT_EQ(link.end(End::kTopside)->sender()->stats().repair_packets_sent, 0u);
  EXPECT_GT(link.end(End::kSubsea)->sender()->stats().repair_packets_sent, 0u);
  EXPECT_GT(link.end(End::kTopside)->receiver()->stats().fragments_repaired, 0u);
  EXPECT_GT(link.end(End::kSubsea)->sender()->stats().fragments_retransmitted, 0u);
}

}  // namespace
}  // namespace fls::link

namespace fls::link {
namespace {

// ---------------------------------------------------------------------------------------------
// The sealed link (issue 8, item 1)

TEST(SecureTransport, DeliversEveryMessageExactlyOnceThroughLossAndAnEavesdropperReadsNone) {
  ImpairmentConfig loss;
  loss.loss = link_sim::IidLoss{.loss_probability = 0.1};
  TwoEnds link(loss, 3);
  link.Open(End::kSubsea, Sealed(End::kSubsea));
  link.Open(End::kTopside, Sealed(End::kTopside));
  std::map<uint64_t, std::vector<uint8_t>> up, down;
  for (uint32_t i = 0; i < 4; ++i) {
    auto b = Bytes(9000, 10 + i);
    up[*link.end(End::kSubsea)->Send(link.now(), MessageClass::kPartialMosaic, b)] = b;
    auto c = Bytes(60, 20 + i);
    down[*link.end(End::kTopside)->Send(link.now(), MessageClass::kCommand, c)] = c;
  }
  ASSERT_TRUE(link.RunUntil(
      [&] {
        return link.end(End::kSubsea)->pending_messages() == 0 &&
               link.end(End::kTopside)->pending_messages() == 0;
      },
      3600));
  EXPECT_EQ(ById(link.got(End::kTopside)), up);
  EXPECT_EQ(ById(link.got(End::kSubsea)), down);
  EXPECT_EQ(link.got(End::kTopside).size(), up.size());
  EXPECT_EQ(link.got(End::kSubsea).size(), down.size());
  // Nothing an eavesdropper heard holds 16 bytes of any message in the clear.
  for (End e : {End::kSubsea, End::kTopside}) {
    for (const auto& packet : link.on_air(e)) {
      for (const auto& [id, m] : e == End::kSubsea ? up : down) {
        for (size_t at = 0; at + 16 <= m.size(); at += 512) {
          EXPECT_FALSE(Contains(packet, std::vector(m.begin() + at, m.begin() + at + 16)));
        }
      }
    }
  }
  const SealStats& s = link.end(End::kTopside)->sealer()->stats();
  EXPECT_GT(s.opened, 0u);
  EXPECT_EQ(s.refused_forged + s.refused_replayed + s.refused_plain, 0u);
}

TEST(SecureTransport, ForgedAndReplayedPacketsAreRefusedCountedAndNeverDelivered) {
  TwoEnds link;
  link.Open(End::kSubsea, Sealed(End::kSubsea));
  link.Open(End::kTopside, Sealed(End::kTopside));
  const auto command = Bytes(40, 5);
  ASSERT_TRUE(link.end(End::kTopside)->Send(link.now(), MessageClass::kCommand, command).ok());
  ASSERT_TRUE(link.RunUntil([&] { return link.end(End::kTopside)->pending_messages() == 0; }, 600));
  ASSERT_EQ(link.got(End::kSubsea).size(), 1u);
  const size_t heard = link.on_air(End::kTopside).size();
  ASSERT_GT(heard, 0u);

  // Replays of everything the vessel sent.
  for (const auto& p : std::vector(link.on_air(End::kTopside))) {
    EXPECT_FALSE(link.Inject(End::kSubsea, p).ok());
  }
  // A forged command: a well-formed plaintext packet, checksum and all.
  const auto forged_plain = EncodePacket(DataPacket{.message_id = 999,
                                                    .fragment_index = 0,
                                                    .fragment_count = 1,
                                                    .poll_id = 1,
                                                    .payload = Bytes(40, 6),
                                                    .rank = 0});
  EXPECT_FALSE(link.Inject(End::kSubsea, forged_plain).ok());
  // Sealed-looking forgeries: a captured packet with its counter changed, and random bytes.
  std::vector<uint8_t> bumped = link.on_air(End::kTopside)[0];
  bumped[1] ^= 0x02;  // Another counter, fresh (0x01 could make it 0, which is malformed).
  EXPECT_FALSE(link.Inject(End::kSubsea, bumped).ok());
  std::vector<uint8_t> noise = Bytes(80, 7);
  noise[0] = static_cast<uint8_t>((kSealedVersion << 6) | (noise[0] & 0x0F));
  noise[1] = 0x05;
  EXPECT_FALSE(link.Inject(End::kSubsea, noise).ok());

  EXPECT_EQ(link.got(End::kSubsea).size(), 1u);  // Still only the genuine command.
  const SealStats& s = link.end(End::kSubsea)->sealer()->stats();
  EXPECT_EQ(s.refused_replayed, heard);
  EXPECT_EQ(s.refused_plain, 1u);
  EXPECT_EQ(s.refused_forged, 2u);
  EXPECT_EQ(link.end(End::kSubsea)->stats().packets_refused, heard + 3);
  // The link still works after the attack.
  ASSERT_TRUE(link.end(End::kTopside)->Send(link.now(), MessageClass::kCommand, Bytes(30, 8)).ok());
  ASSERT_TRUE(link.RunUntil([&] { return link.got(End::kSubsea).size() == 2; }, 600));
}

TEST(SecureTransport, AReplayIsRefusedAfterTheReceiverRestartsAndARestartedSenderIsHeard) {
  const std::string dir = test::TempDir("secure_transport_restart");
  const std::string vehicle = dir + "/vehicle", vessel = dir + "/vessel";
  TwoEnds link;
  link.Open(End::kSubsea, Sealed(End::kSubsea, vehicle));
  link.Open(End::kTopside, Sealed(End::kTopside, vessel));
  ASSERT_TRUE(link.end(End::kTopside)->Send(link.now(), MessageClass::kCommand, Bytes(40, 1)).ok());
  ASSERT_TRUE(link.RunUntil([&] { return link.end(End::kTopside)->pending_messages() == 0; }, 600));
  const auto captured = link.on_air(End::kTopside);

  // Both ends crash and come back from their state directories.
  link.Crash(End::kSubsea);
  link.Crash(End::kTopside);
  link.Open(End::kSubsea, Sealed(End::kSubsea, vehicle));
  link.Open(End::kTopside, Sealed(End::kTopside, vessel));
  for (const auto& p : captured) EXPECT_FALSE(link.Inject(End::kSubsea, p).ok());
  EXPECT_EQ(link.end(End::kSubsea)->sealer()->stats().refused_replayed, captured.size());
  EXPECT_EQ(link.got(End::kSubsea).size(), 1u);
  // The restarted vessel's counters continue above its old ones: its new command is taken.
  const auto second = Bytes(40, 2);
  ASSERT_TRUE(link.end(End::kTopside)->Send(link.now(), MessageClass::kCommand, second).ok());
  ASSERT_TRUE(link.RunUntil([&] { return link.got(End::kSubsea).size() == 2; }, 600));
  EXPECT_EQ(link.got(End::kSubsea)[1].bytes, second);
}

TEST(SecureTransport, EndsWithDifferentKeysOrOnlyOneSealedDeliverNothing) {
  for (bool one_plain : {false, true}) {
    TwoEnds link;
    link.Open(End::kSubsea, Sealed(End::kSubsea, "", 1));
    link.Open(End::kTopside, one_plain ? Options() : Sealed(End::kTopside, "", 2));
    ASSERT_TRUE(link.end(End::kSubsea)->Send(link.now(), MessageClass::kStatus, Bytes(50, 1)).ok());
    ASSERT_TRUE(
        link.end(End::kTopside)->Send(link.now(), MessageClass::kCommand, Bytes(50, 2)).ok());
    link.RunUntil([] { return false; }, 300);
    EXPECT_TRUE(link.got(End::kSubsea).empty()) << one_plain;
    EXPECT_TRUE(link.got(End::kTopside).empty()) << one_plain;
    EXPECT_GT(link.end(End::kSubsea)->stats().packets_refused, 0u);
  }
}

TEST(SecureTransport, FrameModeSealsWholeMessagesAndRefusesPlainOnes) {
  auto vehicle = Transport::Open(Sealed(End::kSubsea), Seconds(0)).value();
  auto vessel = Transport::Open(Sealed(End::kTopside), Seconds(0)).value();
  const auto m = Bytes(500, 3);
  ASSERT_TRUE(vehicle->Send(Seconds(0), MessageClass::kStatus, m).ok());
  auto frames = vehicle->TakeForFrames(Seconds(0));
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_FALSE(Contains(frames[0], std::vector(m.begin(), m.begin() + 16)));
  EXPECT_EQ(vehicle->pending_bytes(), 0u);
  ASSERT_TRUE(vessel->OnFrame(Seconds(1), frames[0]).ok());
  EXPECT_FALSE(vessel->OnFrame(Seconds(1), frames[0]).ok());  // A replay.
  EXPECT_FALSE(vessel->OnFrame(Seconds(1), m).ok());          // Plaintext.
  auto got = vessel->TakeDelivered();
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].bytes, m);
}

}  // namespace
}  // namespace fls::link

namespace fls::link {
namespace {

TEST(Transport, AFullDiskQueuesInMemorySaysSoAndCorruptsNothingStored) {
  const std::string dir = test::TempDir("transport_full_disk");
  std::map<uint64_t, std::vector<uint8_t>> sent;
  size_t stored = 0;
  {
    auto t = Transport::Open(Options(dir), Seconds(0)).value();
    for (uint32_t i = 0; i < 5; ++i) {
      auto b = Bytes(2000, i);
      sent[*t->Send(Seconds(i), MessageClass::kPartialMosaic, b)] = b;
    }
    stored = t->pending_messages();
    const auto before = std::filesystem::file_size(dir + "/outgoing.journal");
    test::FileSizeLimit full(before + 3000);  // Room for one more record, then the disk is full.
    for (uint32_t i = 5; i < 10; ++i) {
      auto b = Bytes(2000, i);
      auto id = t->Send(Seconds(i), MessageClass::kPartialMosaic, b);
      ASSERT_TRUE(id.ok()) << id.status().ToString();  // Degraded, not refused.
      sent[*id] = b;
    }
    EXPECT_EQ(t->pending_messages(), 10u);
    EXPECT_GE(t->stats().messages_not_persisted, 3u);
    EXPECT_NE(t->last_journal_error().find("outgoing.journal"), std::string::npos);
  }
  // What was stored before the disk filled is intact after a restart.
  auto again = Transport::Open(Options(dir), Seconds(0)).value();
  EXPECT_GE(again->stats().messages_restored, stored);
  EXPECT_LE(again->stats().messages_restored, 6u);
}

}  // namespace
}  // namespace fls::link
