// The reliable transport below LinkClient (issue 6, items 5 and 6): packet codec, fragmentation
// and reassembly, and selective-repeat ARQ over the simulated acoustic medium.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <random>
#include <set>
#include <vector>

#include "fls/common/crc32c.h"
#include "fls/common/link/arq.h"
#include "fls/common/link/fragmenter.h"
#include "fls/common/link/packet.h"
#include "fls/link_sim/loss_model.h"
#include "fls/link_sim/medium.h"

namespace fls::link {
namespace {

using link_sim::End;
using link_sim::ImpairmentConfig;
using link_sim::Medium;
using link_sim::ModemConfig;

std::vector<uint8_t> RandomBytes(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<uint8_t> out(n);
  for (auto& b : out) b = static_cast<uint8_t>(rng());
  return out;
}

// `body` with its CRC-32C appended: a packet whose checksum is right, whatever its content.
std::vector<uint8_t> WithCrc(std::vector<uint8_t> body) {
  const uint32_t crc = Crc32c(body);
  for (int i = 0; i < 4; ++i) body.push_back(static_cast<uint8_t>(crc >> (8 * i)));
  return body;
}

DataPacket Data(uint64_t id, uint32_t index, uint32_t count, uint32_t poll,
                std::vector<uint8_t> payload) {
  return DataPacket{.message_id = id,
                    .fragment_index = index,
                    .fragment_count = count,
                    .poll_id = poll,
                    .payload = std::move(payload)};
}

AckPacket SampleAck() {
  std::vector<bool> map(13, false);
  map[0] = map[5] = map[12] = true;
  return AckPacket{.echo_poll_id = 42,
                   .hold_ms = 1500,
                   .more = true,
                   .entries = {AckEntry{.message_id = 7, .complete = true, .received = {}},
                               AckEntry{.message_id = 300000, .complete = false, .received = map}}};
}

// ---------------------------------------------------------------------------------------------
// Packet codec

TEST(Packet, RoundTripsDataAndAckPackets) {
  for (const DataPacket& d : {Data(0, 0, 1, 0, {}), Data(5, 3, 4, 9, RandomBytes(100, 1)),
                              Data(UINT64_MAX, 4095, 4096, kMaxPollId, RandomBytes(2000, 2))}) {
    auto decoded = DecodePacket(EncodePacket(d));
    ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
    const auto& got = std::get<DataPacket>(*decoded);
    EXPECT_EQ(got.message_id, d.message_id);
    EXPECT_EQ(got.fragment_index, d.fragment_index);
    EXPECT_EQ(got.fragment_count, d.fragment_count);
    EXPECT_EQ(got.poll_id, d.poll_id);
    EXPECT_EQ(got.payload, d.payload);
  }
  const AckPacket a = SampleAck();
  auto decoded = DecodePacket(EncodePacket(a));
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  const auto& got = std::get<AckPacket>(*decoded);
  EXPECT_EQ(got.echo_poll_id, 42u);
  EXPECT_EQ(got.hold_ms, 1500u);
  EXPECT_TRUE(got.more);
  ASSERT_EQ(got.entries.size(), 2u);
  EXPECT_TRUE(got.entries[0].complete);
  EXPECT_EQ(got.entries[1].message_id, 300000u);
  EXPECT_EQ(got.entries[1].received, a.entries[1].received);
  EXPECT_EQ(EncodePacket(a).size(),
            AckBytes(42, 1500, 2, AckEntryBytes(a.entries[0]) + AckEntryBytes(a.entries[1])));
}

TEST(Packet, HeaderOverheadIsAFewBytesOfA2048BytePacket) {
  constexpr size_t kPacket = 2048;
  const std::vector<uint8_t> message(20000, 0xab);
  for (uint64_t id : {uint64_t{5}, uint64_t{1000}, uint64_t{1} << 20}) {
    auto frags = FragmentMessage(id, message, kPacket);
    ASSERT_TRUE(frags.ok());
    const size_t payload = frags->front().payload.size();
    const size_t plain = EncodePacket(frags->front()).size() - payload;
    std::printf(
        "[ info ] message id %llu, %zu fragments: %zu header+CRC bytes per 2,048-byte "
        "packet (%zu with the poll id), %zu payload bytes = %.2f %% overhead\n",
        static_cast<unsigned long long>(id), frags->size(), plain, plain + 1, payload,
        100.0 * static_cast<double>(kPacket - payload) / kPacket);
    EXPECT_LE(plain, 11u);
    EXPECT_LE(kPacket - payload, 12u);
    auto poll = frags->back();
    poll.poll_id = kMaxPollId;
    poll.payload.resize(payload);
    EXPECT_LE(EncodePacket(poll).size(), kPacket) << "a full fragment with a poll must still fit";
  }
  EXPECT_EQ(EncodePacket(Data(1000, 3, 10, 0, std::vector<uint8_t>(100))).size(), 100u + 9u);
}

TEST(Packet, RefusesEveryTruncation) {
  const std::vector<std::vector<uint8_t>> packets = {
      EncodePacket(Data(1000, 3, 10, 9, RandomBytes(40, 3))), EncodePacket(SampleAck()),
      EncodePacket(Data(1, 0, 1, 0, {}))};
  for (const auto& p : packets) {
    for (size_t n = 0; n < p.size(); ++n) {
      auto r = DecodePacket(std::span(p.data(), n));
      EXPECT_FALSE(r.ok()) << "prefix of " << n << " bytes";
      EXPECT_FALSE(r.status().message().empty());
    }
  }
}

TEST(Packet, RefusesEverySingleAndDoubleBitFlip) {
  const std::vector<std::vector<uint8_t>> packets = {
      EncodePacket(Data(1000, 3, 10, 9, RandomBytes(40, 4))), EncodePacket(SampleAck())};
  for (const auto& p : packets) {
    for (size_t bit = 0; bit < 8 * p.size(); ++bit) {
      auto q = p;
      q[bit / 8] ^= static_cast<uint8_t>(1u << (bit % 8));
      EXPECT_FALSE(DecodePacket(q).ok()) << "bit " << bit;
      const size_t other = (bit * 7 + 3) % (8 * p.size());
      if (other == bit) continue;
      q[other / 8] ^= static_cast<uint8_t>(1u << (other % 8));
      EXPECT_FALSE(DecodePacket(q).ok()) << "bits " << bit << " and " << other;
    }
  }
}

TEST(Packet, RefusesMalformedFieldsEvenWithAGoodChecksum) {
  struct Case {
    const char* what;
    std::vector<uint8_t> body;
  };
  const std::vector<Case> cases = {
      {"version 0", {0x00, 1, 0, 1}},
      {"version 2", {0x80, 1, 0, 1}},
      {"kind 3", {0x70, 1, 0, 1}},
      {"repair without its fields", {0x60, 1, 0, 1}},
      {"reserved bit of an ack", {0x52, 0, 0, 0}},
      {"count 0", {0x40, 1, 0, 0}},
      {"index = count", {0x40, 1, 2, 2}},
      {"count too large", {0x40, 1, 0, 0x81, 0x40}},  // 8193.
      {"overlong varint", {0x40, 0x81, 0x00, 0, 1}},
      {"varint past the end", {0x40, 0x81}},
      {"64-bit overflow", {0x40, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x02, 0, 1}},
      {"poll flag without id", {0x41, 1, 0, 1}},
      {"poll id 0", {0x41, 1, 0, 1, 0}},
      {"poll id too large", {0x41, 1, 0, 1, 0x80, 0x01}},
      {"ack entry count too large", {0x50, 0, 0, 100, 1, 0}},
      {"ack bitmap past the end", {0x50, 0, 0, 1, 1, 20, 0xff}},
      {"ack padding bits", {0x50, 0, 0, 1, 1, 3, 0x0f}},
      {"ack trailing bytes", {0x50, 0, 0, 1, 1, 0, 0x00}},
      {"ack echo too large", {0x50, 0x80, 0x01, 0, 0}},
      {"ack without fields", {0x50}},
  };
  for (const Case& c : cases) {
    auto r = DecodePacket(WithCrc(c.body));
    EXPECT_FALSE(r.ok()) << c.what;
    EXPECT_EQ(r.status().code(), Status::Code::kCorruption) << c.what;
    EXPECT_NE(r.status().message().find("link packet"), std::string::npos) << c.what;
  }
  // The smallest good ones next to them.
  EXPECT_TRUE(DecodePacket(WithCrc({0x40, 1, 0, 1})).ok());
  EXPECT_TRUE(DecodePacket(WithCrc({0x50, 0, 0, 0})).ok());
}

TEST(Packet, ArbitraryBytesAreRefusedOrDecodeCanonically) {
  std::mt19937 rng(11);
  size_t decoded = 0;
  for (int i = 0; i < 20000; ++i) {
    const size_t n = rng() % 24;
    std::vector<uint8_t> body = RandomBytes(n, static_cast<uint32_t>(rng()));
    if (!body.empty()) body[0] = static_cast<uint8_t>(0x40 | (body[0] & 0x31));  // Plausible.
    const auto bytes = (i % 2 == 0) ? WithCrc(body) : body;
    auto r = DecodePacket(bytes);
    if (r.ok()) {
      ++decoded;
      EXPECT_EQ(EncodePacket(*r), bytes) << "a packet that decodes re-encodes to the same bytes";
    }
  }
  EXPECT_GT(decoded, 0u);
}

// ---------------------------------------------------------------------------------------------
// Fragmentation and reassembly

std::vector<DataPacket> Fragments(uint64_t id, const std::vector<uint8_t>& message,
                                  size_t packet_bytes) {
  auto f = FragmentMessage(id, message, packet_bytes);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return f.ok() ? std::move(f).value() : std::vector<DataPacket>{};
}

TEST(Fragmenter, PacketsFitTheModemAndCarryTheWholeMessage) {
  for (size_t packet : {size_t{32}, size_t{192}, size_t{2048}}) {
    for (size_t n : {size_t{0}, size_t{1}, packet - 9, packet, 5 * packet + 3, 40 * packet}) {
      const auto message = RandomBytes(n, static_cast<uint32_t>(n));
      const auto frags = Fragments(77, message, packet);
      ASSERT_FALSE(frags.empty());
      std::vector<uint8_t> joined;
      for (size_t i = 0; i < frags.size(); ++i) {
        auto with_poll = frags[i];
        with_poll.poll_id = kMaxPollId;
        EXPECT_LE(EncodePacket(with_poll).size(), packet);
        EXPECT_EQ(frags[i].fragment_index, i);
        EXPECT_EQ(frags[i].fragment_count, frags.size());
        if (i + 1 < frags.size()) {
          EXPECT_EQ(frags[i].payload.size(), frags[0].payload.size());
        }
        joined.insert(joined.end(), frags[i].payload.begin(), frags[i].payload.end());
      }
      EXPECT_EQ(joined, message);
    }
  }
}

TEST(Fragmenter, RefusesMessagesWhoseBitmapWouldNotFitOneAck) {
  EXPECT_FALSE(FragmentMessage(1, std::vector<uint8_t>(100000), 32).ok());
  EXPECT_FALSE(FragmentMessage(1, std::vector<uint8_t>(10), 8).ok());
  EXPECT_FALSE(FragmentMessage(1, std::vector<uint8_t>(kMaxFragmentCount * 2048), 2048).ok());
}

ReassemblerConfig Limits(size_t messages, size_t bytes, double expiry_s) {
  return ReassemblerConfig{
      .max_messages = messages, .max_bytes = bytes, .expiry_s = expiry_s, .completed_window = 16};
}

TEST(Reassembler, ReassemblesAnyOrderWithDuplicatesOnce) {
  const auto message = RandomBytes(10000, 5);
  const auto frags = Fragments(9, message, 256);
  ASSERT_GT(frags.size(), 30u);
  std::mt19937 rng(3);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<DataPacket> order = frags;
    for (int d = 0; d < 15; ++d) order.push_back(frags[rng() % frags.size()]);  // Duplicates.
    std::shuffle(order.begin(), order.end(), rng);
    Reassembler r(Limits(4, 1 << 20, 60));
    int completed = 0;
    std::vector<bool> seen(frags.size(), false);
    size_t distinct = 0;
    for (const auto& f : order) {
      if (!seen[f.fragment_index]) ++distinct;
      seen[f.fragment_index] = true;
      auto out = r.Add(Seconds(1), f);
      if (out.kind == Reassembler::Outcome::Kind::kCompleted) {
        ++completed;
        EXPECT_EQ(distinct, frags.size()) << "completed before every fragment arrived";
        EXPECT_EQ(out.message, message);
      }
      EXPECT_NE(out.kind, Reassembler::Outcome::Kind::kRefused) << out.reason;
    }
    EXPECT_EQ(completed, 1);
    EXPECT_EQ(r.messages_in_progress(), 0u);
    EXPECT_EQ(r.bytes_held(), 0u);
  }
}

TEST(Reassembler, InterleavedMessagesWithAMissingFragmentAreNotDelivered) {
  const auto a = RandomBytes(3000, 1), b = RandomBytes(3000, 2);
  auto fa = Fragments(1, a, 200), fb = Fragments(2, b, 200);
  fb.erase(fb.begin() + 4);  // Lost.
  Reassembler r(Limits(4, 1 << 20, 60));
  std::map<uint64_t, std::vector<uint8_t>> done;
  for (size_t i = 0; i < std::max(fa.size(), fb.size()); ++i) {
    for (auto* f : {&fa, &fb}) {
      if (i >= f->size()) continue;
      auto out = r.Add(Seconds(0), (*f)[f->size() - 1 - i]);
      if (out.kind == Reassembler::Outcome::Kind::kCompleted) {
        done[(*f)[0].message_id] = out.message;
      }
    }
  }
  ASSERT_EQ(done.size(), 1u);
  EXPECT_EQ(done[1], a);
  ASSERT_NE(r.Received(2), nullptr);
  EXPECT_FALSE((*r.Received(2))[4]);
  EXPECT_EQ(std::count(r.Received(2)->begin(), r.Received(2)->end(), true),
            static_cast<long>(fb.size()));
}

TEST(Reassembler, ExpiryOfAStalePartialFreesItsMemory) {
  Reassembler r(Limits(4, 1 << 20, 30));
  const auto frags = Fragments(1, RandomBytes(1000, 1), 100);
  r.Add(Seconds(0), frags[0]);
  r.Add(Seconds(10), frags[1]);
  EXPECT_GT(r.bytes_held(), 0u);
  EXPECT_EQ(r.Expire(Seconds(39)), 0u) << "idle 29 s of 30";
  EXPECT_EQ(r.Expire(Seconds(40)), 1u);
  EXPECT_EQ(r.messages_in_progress(), 0u);
  EXPECT_EQ(r.bytes_held(), 0u);
  EXPECT_EQ(r.stats().messages_expired, 1u);
  // The rest alone never completes it.
  for (size_t i = 2; i < frags.size(); ++i) {
    EXPECT_NE(r.Add(Seconds(41), frags[i]).kind, Reassembler::Outcome::Kind::kCompleted);
  }
}

TEST(Reassembler, RefusesBeyondItsMemoryLimits) {
  Reassembler r(Limits(2, 300, 60));
  const auto f1 = Fragments(1, RandomBytes(500, 1), 100);
  const auto f2 = Fragments(2, RandomBytes(500, 2), 100);
  const auto f3 = Fragments(3, RandomBytes(500, 3), 100);
  EXPECT_EQ(r.Add(Seconds(0), f1[0]).kind, Reassembler::Outcome::Kind::kAccepted);
  EXPECT_EQ(r.Add(Seconds(0), f2[0]).kind, Reassembler::Outcome::Kind::kAccepted);
  auto third = r.Add(Seconds(0), f3[0]);
  EXPECT_EQ(third.kind, Reassembler::Outcome::Kind::kRefused);
  EXPECT_NE(third.reason.find("max_messages"), std::string::npos) << third.reason;
  EXPECT_EQ(r.Add(Seconds(0), f1[1]).kind, Reassembler::Outcome::Kind::kAccepted);
  auto over = r.Add(Seconds(0), f1[2]);
  EXPECT_EQ(over.kind, Reassembler::Outcome::Kind::kRefused);
  EXPECT_NE(over.reason.find("max_bytes"), std::string::npos) << over.reason;
  EXPECT_LE(r.bytes_held(), 300u);
}

TEST(Reassembler, RefusesAFragmentCountThatChanges) {
  Reassembler r(Limits(2, 1 << 20, 60));
  EXPECT_EQ(r.Add(Seconds(0), Data(1, 0, 3, 0, {1})).kind, Reassembler::Outcome::Kind::kAccepted);
  EXPECT_EQ(r.Add(Seconds(0), Data(1, 1, 4, 0, {2})).kind, Reassembler::Outcome::Kind::kRefused);
  EXPECT_EQ(r.Add(Seconds(0), Data(1, 0, 3, 0, {1})).kind, Reassembler::Outcome::Kind::kDuplicate);
}

// ---------------------------------------------------------------------------------------------
// ARQ over the simulated medium

struct Offered {
  uint64_t id;
  Seconds at;
  double ttl_s;
  std::vector<uint8_t> bytes;
};

struct RunResult {
  std::map<uint64_t, int> delivered_count;
  std::map<uint64_t, Seconds> delivered_at;
  std::map<uint64_t, std::vector<uint8_t>> delivered_bytes;
  std::vector<ArqEvent> events;
  Seconds last_delivery{0};
  Seconds end{0};
};

// Drives a sender on the subsea end and a receiver on the topside end of `medium` until `until`
// or until nothing is left to do. Each end hands a packet to its modem only when the modem's
// queue is empty, as a modem driver asking for data would.
RunResult RunLink(Medium& medium, ArqSender& sender, ArqReceiver& receiver,
                  std::vector<Offered> messages, Seconds until) {
  RunResult out;
  std::sort(messages.begin(), messages.end(),
            [](const Offered& a, const Offered& b) { return a.at < b.at; });
  size_t next_message = 0;
  Seconds now{0};
  int stalls = 0;
  for (int iter = 0; iter < 2'000'000 && now <= until; ++iter) {
    while (next_message < messages.size() && messages[next_message].at <= now) {
      const Offered& m = messages[next_message++];
      EXPECT_TRUE(sender.Send(now, m.id, m.bytes, m.ttl_s).ok());
    }
    for (auto& p : medium.TakeArrived(now, End::kTopside)) {
      (void)receiver.OnPacket(now, p.bytes);  // Garbled ones are refused and counted.
    }
    for (auto& p : medium.TakeArrived(now, End::kSubsea)) (void)sender.OnPacket(now, p.bytes);
    for (auto& d : receiver.TakeDelivered()) {
      ++out.delivered_count[d.id];
      out.delivered_at[d.id] = d.at;
      out.delivered_bytes[d.id] = std::move(d.bytes);
      out.last_delivery = d.at;
    }
    for (auto& e : sender.TakeEvents()) out.events.push_back(e);
    if (medium.queued(End::kSubsea) == 0) {
      if (auto p = sender.NextPacket(now)) {
        EXPECT_TRUE(medium.Offer(now, End::kSubsea, *p).ok());
      }
    }
    if (medium.queued(End::kTopside) == 0) {
      if (auto p = receiver.NextPacket(now)) {
        EXPECT_TRUE(medium.Offer(now, End::kTopside, *p).ok());
      }
    }
    std::optional<Seconds> next = medium.NextEvent();
    auto take = [&next](std::optional<Seconds> t) {
      if (t && (!next || *t < *next)) next = t;
    };
    if (medium.queued(End::kSubsea) == 0) take(sender.NextTimer(now));
    if (medium.queued(End::kTopside) == 0) take(receiver.NextTimer());
    if (next_message < messages.size()) take(messages[next_message].at);
    if (!next) break;
    if (*next <= now) {
      if (++stalls > 100) {
        ADD_FAILURE() << "the simulation stalls at " << now.count() << " s";
        break;
      }
      continue;
    }
    stalls = 0;
    now = *next;
  }
  out.end = now;
  for (auto& e : sender.TakeEvents()) out.events.push_back(e);
  return out;
}

std::vector<Offered> Messages(size_t count, size_t min_bytes, size_t max_bytes, double ttl_s,
                              double every_s, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<Offered> out;
  for (size_t i = 0; i < count; ++i) {
    const size_t n = min_bytes + rng() % (max_bytes - min_bytes + 1);
    out.push_back(Offered{.id = 1000 + i * 3,
                          .at = Seconds(every_s * static_cast<double>(i)),
                          .ttl_s = ttl_s,
                          .bytes = RandomBytes(n, static_cast<uint32_t>(rng()))});
  }
  return out;
}

ModemConfig Clean5400() {
  auto m = link_sim::ModemPreset("clean-5400");
  EXPECT_TRUE(m.ok());
  return *m;
}

// Every message arrives once, intact, within its TTL, and the sender confirms every one.
void ExpectExactlyOnceWithinTtl(const std::vector<Offered>& messages, const RunResult& r) {
  std::map<uint64_t, int> confirmed;
  for (const ArqEvent& e : r.events) {
    EXPECT_EQ(e.kind, ArqEvent::Kind::kConfirmed) << "message " << e.message_id << " expired";
    ++confirmed[e.message_id];
  }
  for (const Offered& m : messages) {
    ASSERT_EQ(r.delivered_count.count(m.id), 1u) << "message " << m.id << " not delivered";
    EXPECT_EQ(r.delivered_count.at(m.id), 1) << "message " << m.id;
    EXPECT_EQ(r.delivered_bytes.at(m.id), m.bytes) << "message " << m.id;
    EXPECT_LT((r.delivered_at.at(m.id) - m.at).count(), m.ttl_s) << "message " << m.id;
    EXPECT_EQ(confirmed[m.id], 1) << "message " << m.id;
  }
  EXPECT_EQ(r.delivered_count.size(), messages.size());
}

ArqSenderConfig SenderConfig() {
  return ArqSenderConfig{.packet_bytes = 2048,
                         .batch_packets = 8,
                         .initial_rto_s = 30.0,
                         .min_rto_s = 4.0,
                         .max_rto_s = 600.0,
                         .clock_granularity_s = 0.1,
                         .max_backoff = 4.0,
                         .max_messages = 256,
                         .fec_group = 0,
                         .fec_min_rank = kRankPartialMosaic};
}

ArqReceiverConfig ReceiverConfig() {
  return ArqReceiverConfig{.packet_bytes = 2048,
                           .ack_delay_s = 8.0,
                           .dedup_window = 4096,
                           .reassembly = ReassemblerConfig{}};
}

void RunLossy(const ImpairmentConfig& impairments, uint64_t seed, const char* name) {
  auto medium = Medium::Create(Clean5400(), impairments, seed);
  ASSERT_TRUE(medium.ok()) << medium.status().ToString();
  ArqSender sender(SenderConfig());
  ArqReceiver receiver(ReceiverConfig());
  const auto messages = Messages(25, 100, 12000, 1200.0, 20.0, static_cast<uint32_t>(seed));
  const RunResult r = RunLink(*medium, sender, receiver, messages, Seconds(20000));
  ExpectExactlyOnceWithinTtl(messages, r);
  double worst_latency_s = 0.0;
  for (const Offered& m : messages) {
    if (r.delivered_at.contains(m.id)) {
      worst_latency_s = std::max(worst_latency_s, (r.delivered_at.at(m.id) - m.at).count());
    }
  }
  const auto& s = sender.stats();
  std::printf(
      "[ info ] %s: %llu packets sent (%llu retransmitted), %llu timeouts, %llu acks, "
      "srtt %.2f s, rto %.2f s, receiver refused %llu, duplicates %llu+%llu, "
      "last delivery %.0f s, worst latency %.0f s\n",
      name, static_cast<unsigned long long>(s.packets_sent),
      static_cast<unsigned long long>(s.fragments_retransmitted),
      static_cast<unsigned long long>(s.timeouts), static_cast<unsigned long long>(s.acks_received),
      sender.srtt_s().value_or(0), sender.rto_s(),
      static_cast<unsigned long long>(receiver.stats().packets_refused),
      static_cast<unsigned long long>(receiver.stats().fragments_duplicate),
      static_cast<unsigned long long>(receiver.stats().messages_duplicate), r.last_delivery.count(),
      worst_latency_s);
}

TEST(Arq, DeliversEveryMessageExactlyOnceOverTenPercentIidLoss) {
  ImpairmentConfig imp;
  imp.loss = link_sim::IidLoss{.loss_probability = 0.10};
  for (uint64_t seed : {1, 2, 3}) RunLossy(imp, seed, "10 % i.i.d.");
}

TEST(Arq, DeliversEveryMessageExactlyOnceOverThirtyPercentBurstyLoss) {
  ImpairmentConfig imp;
  // Bursts of 3 packets on average, 30 % of packets lost in the long run.
  imp.loss = link_sim::GilbertElliottLoss{.p_good_to_bad = 0.3 / 0.7 / 3.0,
                                          .p_bad_to_good = 1.0 / 3.0,
                                          .loss_good = 0.0,
                                          .loss_bad = 1.0};
  for (uint64_t seed : {4, 5, 6}) RunLossy(imp, seed, "30 % bursty");
}

TEST(Arq, DeliversEveryMessageExactlyOnceDespiteReorderingDuplicatesAndCorruption) {
  ImpairmentConfig imp;
  imp.loss = link_sim::IidLoss{.loss_probability = 0.05};
  imp.reorder_probability = 0.2;
  imp.reorder_delay_s = 7.0;
  imp.duplicate_probability = 0.2;
  imp.corruption_probability = 0.05;
  for (uint64_t seed : {7, 8}) RunLossy(imp, seed, "reorder+dup+corrupt");
}

TEST(Arq, MessageWhoseTtlPassesIsReportedExpiredAndNotDelivered) {
  ImpairmentConfig imp;
  imp.outages = {link_sim::Outage{.start_s = 0.0, .end_s = 1000.0}};
  auto medium = Medium::Create(Clean5400(), imp, 9);
  ASSERT_TRUE(medium.ok());
  ArqSender sender(SenderConfig());
  ArqReceiver receiver(ReceiverConfig());
  const std::vector<Offered> messages = {
      Offered{.id = 1, .at = Seconds(0), .ttl_s = 300.0, .bytes = RandomBytes(5000, 1)},
      Offered{.id = 2, .at = Seconds(1100), .ttl_s = 300.0, .bytes = RandomBytes(5000, 2)}};
  const RunResult r = RunLink(*medium, sender, receiver, messages, Seconds(3000));
  EXPECT_EQ(r.delivered_count.count(1), 0u) << "an expired message must not be delivered";
  EXPECT_EQ(r.delivered_count.count(2), 1u) << "the link works again after the outage";
  ASSERT_EQ(r.events.size(), 2u);
  EXPECT_EQ(r.events[0].kind, ArqEvent::Kind::kExpired);
  EXPECT_EQ(r.events[0].message_id, 1u);
  EXPECT_NEAR(r.events[0].at.count(), 300.0, 1e-6);
  EXPECT_EQ(r.events[0].fragments_acked, 0u);
  EXPECT_EQ(r.events[1].kind, ArqEvent::Kind::kConfirmed);
  EXPECT_EQ(sender.stats().messages_expired, 1u);
  EXPECT_GE(sender.stats().timeouts, 2u) << "retried while the link was out";
  EXPECT_EQ(receiver.reassembler().messages_in_progress(), 0u);
}

TEST(Arq, RtoAdaptsToAMeasuredRoundTripOfSeveralSeconds) {
  ModemConfig modem = Clean5400();
  modem.distance_m = 4500.0;  // 3 s each way.
  auto medium = Medium::Create(modem, ImpairmentConfig{}, 10);
  ASSERT_TRUE(medium.ok());
  ArqSender sender(SenderConfig());
  ArqReceiver receiver(ReceiverConfig());
  EXPECT_DOUBLE_EQ(sender.rto_s(), 30.0);
  // One small message at a time: each batch is one packet, polled, answered at once.
  const auto messages = Messages(20, 200, 200, 3600.0, 30.0, 11);
  const RunResult r = RunLink(*medium, sender, receiver, messages, Seconds(5000));
  ExpectExactlyOnceWithinTtl(messages, r);
  const DataPacket probe = FragmentMessage(1000, messages[0].bytes, 2048)->front();
  const double data_air_s = link_sim::AirTime(modem, EncodePacket(probe).size() + 1).count();
  const double ack_air_s = link_sim::AirTime(modem, 12).count();
  const double expected_rtt_s = data_air_s + 3.0 + ack_air_s + 3.0;
  ASSERT_TRUE(sender.srtt_s().has_value());
  std::printf("[ info ] measured srtt %.3f s (expected %.3f s), rttvar %.3f s, rto %.3f s\n",
              *sender.srtt_s(), expected_rtt_s, sender.rttvar_s(), sender.rto_s());
  EXPECT_NEAR(*sender.srtt_s(), expected_rtt_s, 0.1);
  EXPECT_GE(sender.rto_s(), *sender.srtt_s());
  EXPECT_LT(sender.rto_s(), *sender.srtt_s() + 1.0) << "a steady round trip: small variance";
  EXPECT_EQ(sender.stats().timeouts, 0u);
  EXPECT_EQ(sender.stats().fragments_retransmitted, 0u);
}

TEST(Arq, RtoHasAFloorAndABoundedBackoffWithoutAnswers) {
  ArqSender sender(SenderConfig());
  ASSERT_TRUE(sender.Send(Seconds(0), 1, RandomBytes(10, 1), 10000).ok());
  auto p = sender.NextPacket(Seconds(0));
  ASSERT_TRUE(p.has_value());
  // An immediate answer (a round trip of 0) still leaves the RTO at its floor.
  ArqReceiver receiver(ReceiverConfig());
  ASSERT_TRUE(receiver.OnPacket(Seconds(0), *p).ok());
  ASSERT_TRUE(sender.Send(Seconds(0), 2, RandomBytes(10, 2), 10000).ok());
  auto ack = receiver.NextPacket(Seconds(0));
  ASSERT_TRUE(ack.has_value());
  ASSERT_TRUE(sender.OnPacket(Seconds(0), *ack).ok());
  EXPECT_DOUBLE_EQ(sender.rto_s(), 4.0);
  // Message 2 goes out; nothing answers: it is sent again at each RTO, doubling.
  ASSERT_TRUE(sender.NextPacket(Seconds(0)).has_value());
  EXPECT_FALSE(sender.NextPacket(Seconds(3.9)).has_value());
  EXPECT_TRUE(sender.NextPacket(Seconds(4.0)).has_value());
  EXPECT_DOUBLE_EQ(sender.rto_s(), 8.0);
  EXPECT_FALSE(sender.NextPacket(Seconds(11.9)).has_value());
  EXPECT_TRUE(sender.NextPacket(Seconds(12.0)).has_value());
  EXPECT_DOUBLE_EQ(sender.rto_s(), 16.0);
  EXPECT_TRUE(sender.NextPacket(Seconds(28.0)).has_value());
  EXPECT_DOUBLE_EQ(sender.rto_s(), 16.0) << "backoff stops at max_backoff x the estimate";
  EXPECT_TRUE(sender.NextPacket(Seconds(44.0)).has_value());
  EXPECT_EQ(sender.stats().timeouts, 4u);
  EXPECT_EQ(sender.stats().fragments_retransmitted, 4u);
}

TEST(ArqReceiver, DeliversEachMessageOnceWhenEveryPacketIsReplayed) {
  ArqReceiver receiver(ReceiverConfig());
  std::vector<std::vector<uint8_t>> packets;
  for (uint64_t id : {1, 2, 3}) {
    for (auto f : Fragments(id, RandomBytes(5000, static_cast<uint32_t>(id)), 1000)) {
      packets.push_back(EncodePacket(f));
    }
  }
  size_t delivered = 0;
  for (int round = 0; round < 3; ++round) {
    for (const auto& p : packets) (void)receiver.OnPacket(Seconds(round), p);
    delivered += receiver.TakeDelivered().size();
  }
  EXPECT_EQ(delivered, 3u);
  EXPECT_EQ(receiver.stats().messages_delivered, 3u);
  EXPECT_EQ(receiver.stats().messages_duplicate, 2 * packets.size());
  // Its ACK, without a poll, falls due after ack_delay_s and reports all three complete.
  EXPECT_FALSE(receiver.NextPacket(Seconds(9.9)).has_value());
  auto ack = receiver.NextPacket(Seconds(10.0));
  ASSERT_TRUE(ack.has_value());
  auto decoded = DecodePacket(*ack);
  ASSERT_TRUE(decoded.ok());
  const auto& a = std::get<AckPacket>(*decoded);
  EXPECT_EQ(a.echo_poll_id, 0u);
  ASSERT_EQ(a.entries.size(), 3u);
  for (const auto& e : a.entries) EXPECT_TRUE(e.complete);
}

TEST(ArqSender, AnOutrankingMessageGoesNextAfterThePacketOnTheModem) {
  ArqSender sender(SenderConfig());
  const auto mosaic = RandomBytes(30000, 5);  // 15 fragments of 2,048-byte packets.
  ASSERT_TRUE(sender.Send(Seconds(0), 1, mosaic, 1000, link::kRankPartialMosaic).ok());
  auto id_of = [](const std::vector<uint8_t>& bytes) {
    auto p = DecodePacket(bytes);
    EXPECT_TRUE(p.ok());
    return std::get<DataPacket>(*p);
  };
  EXPECT_EQ(id_of(*sender.NextPacket(Seconds(0))).message_id, 1u);
  EXPECT_EQ(id_of(*sender.NextPacket(Seconds(1))).message_id, 1u);
  const std::vector<uint8_t> status(60, 7);
  ASSERT_TRUE(sender.Send(Seconds(2), 2, status, 100, link::kRankStatus).ok());
  // Another of the same rank as the mosaic waits its turn.
  ASSERT_TRUE(sender.Send(Seconds(2), 3, status, 100, link::kRankPartialMosaic).ok());
  EXPECT_EQ(id_of(*sender.NextPacket(Seconds(2))).message_id, 2u);
  // The batch keeps its size: eight packets, the last one polling.
  std::vector<DataPacket> rest;
  while (auto p = sender.NextPacket(Seconds(3))) rest.push_back(id_of(*p));
  ASSERT_EQ(rest.size(), 5u);
  for (const DataPacket& d : rest) EXPECT_EQ(d.message_id, 1u);
  EXPECT_NE(rest.back().poll_id, 0u);
  EXPECT_TRUE(sender.awaiting_ack());
}

TEST(ArqSender, RefusesReusedIdsBadTtlsAndOversizedMessages) {
  ArqSenderConfig config = SenderConfig();
  config.max_messages = 2;
  ArqSender sender(config);
  EXPECT_TRUE(sender.Send(Seconds(0), 1, RandomBytes(10, 1), 60).ok());
  EXPECT_EQ(sender.Send(Seconds(0), 1, RandomBytes(10, 1), 60).code(),
            Status::Code::kInvalidArgument);
  EXPECT_EQ(sender.Send(Seconds(0), 2, RandomBytes(10, 1), 0).code(),
            Status::Code::kInvalidArgument);
  EXPECT_EQ(sender.Send(Seconds(0), 2, std::vector<uint8_t>(kMaxFragmentCount * 2048), 60).code(),
            Status::Code::kInvalidArgument);
  EXPECT_TRUE(sender.Send(Seconds(0), 2, RandomBytes(10, 1), 60).ok());
  EXPECT_EQ(sender.Send(Seconds(0), 3, RandomBytes(10, 1), 60).code(), Status::Code::kUnavailable);
  EXPECT_FALSE(ValidateArqSenderConfig(ArqSenderConfig{.packet_bytes = 8,
                                                       .batch_packets = 8,
                                                       .initial_rto_s = 30.0,
                                                       .min_rto_s = 4.0,
                                                       .max_rto_s = 600.0,
                                                       .clock_granularity_s = 0.1,
                                                       .max_backoff = 4.0,
                                                       .max_messages = 2,
                                                       .fec_group = 0,
                                                       .fec_min_rank = kRankPartialMosaic})
                   .ok());
  EXPECT_TRUE(ValidateArqSenderConfig(SenderConfig()).ok());
  EXPECT_TRUE(ValidateArqReceiverConfig(ReceiverConfig()).ok());
}

TEST(Arq, LostPollIsAnsweredByTheDelayedAckWithoutWaitingForTheRto) {
  ArqSenderConfig config = SenderConfig();
  config.batch_packets = 3;
  ArqSender sender(config);
  ArqReceiver receiver(ReceiverConfig());
  ASSERT_TRUE(sender.Send(Seconds(0), 1, RandomBytes(5000, 1), 600).ok());  // 3 fragments.
  std::vector<std::vector<uint8_t>> batch;
  while (auto p = sender.NextPacket(Seconds(0))) batch.push_back(*p);
  ASSERT_EQ(batch.size(), 3u);
  EXPECT_TRUE(sender.awaiting_ack());
  // Fragment 1 and the poll (fragment 2) are lost.
  ASSERT_TRUE(receiver.OnPacket(Seconds(3), batch[0]).ok());
  EXPECT_FALSE(receiver.NextPacket(Seconds(10.9)).has_value());
  auto ack = receiver.NextPacket(Seconds(11));
  ASSERT_TRUE(ack.has_value());
  ASSERT_TRUE(sender.OnPacket(Seconds(12), *ack).ok());
  EXPECT_FALSE(sender.awaiting_ack());
  // Only the two missing fragments go again, at once, the last one polling.
  auto r1 = sender.NextPacket(Seconds(12));
  auto r2 = sender.NextPacket(Seconds(12));
  ASSERT_TRUE(r1 && r2);
  EXPECT_FALSE(sender.NextPacket(Seconds(12)).has_value());
  EXPECT_EQ(*r1, batch[1]);
  EXPECT_EQ(std::get<DataPacket>(*DecodePacket(*r2)).fragment_index, 2u);
  ASSERT_TRUE(receiver.OnPacket(Seconds(15), *r1).ok());
  ASSERT_TRUE(receiver.OnPacket(Seconds(18), *r2).ok());
  ASSERT_EQ(receiver.TakeDelivered().size(), 1u);
  auto final_ack = receiver.NextPacket(Seconds(18));
  ASSERT_TRUE(final_ack.has_value());
  ASSERT_TRUE(sender.OnPacket(Seconds(20), *final_ack).ok());
  const auto events = sender.TakeEvents();
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, ArqEvent::Kind::kConfirmed);
  EXPECT_EQ(sender.stats().timeouts, 0u);
  EXPECT_EQ(sender.stats().rtt_samples, 1u) << "only the answered poll gives a sample";
}

TEST(ArqReceiver, SplitsAnAckThatDoesNotFitOnePacket) {
  ArqReceiverConfig config = ReceiverConfig();
  config.packet_bytes = 64;
  ArqReceiver receiver(config);
  for (uint64_t id = 1; id <= 20; ++id) {
    auto frags = Fragments(id, RandomBytes(400, static_cast<uint32_t>(id)), 64);
    frags.back().poll_id = id == 20 ? 5 : 0;
    ASSERT_TRUE(receiver.OnPacket(Seconds(1), EncodePacket(frags.back())).ok());
  }
  std::set<uint64_t> reported;
  size_t acks = 0;
  while (auto ack = receiver.NextPacket(Seconds(2))) {
    ASSERT_LE(ack->size(), 64u);
    auto a = std::get<AckPacket>(*DecodePacket(*ack));
    EXPECT_EQ(a.echo_poll_id, 5u);
    for (const auto& e : a.entries) reported.insert(e.message_id);
    ++acks;
    EXPECT_EQ(a.more, reported.size() < 20) << "ack " << acks;
    ASSERT_LT(acks, 50u);
  }
  EXPECT_GT(acks, 1u);
  EXPECT_EQ(reported.size(), 20u);
}

TEST(ArqReceiver, RefusesGarbledPacketsWithAReasonAndCountsThem) {
  ArqReceiver receiver(ReceiverConfig());
  auto p = EncodePacket(Data(1, 0, 2, 0, RandomBytes(100, 1)));
  p[20] ^= 0x10;
  const Status s = receiver.OnPacket(Seconds(0), p);
  EXPECT_EQ(s.code(), Status::Code::kCorruption);
  EXPECT_NE(s.message().find("checksum"), std::string::npos) << s.message();
  EXPECT_FALSE(receiver.OnPacket(Seconds(0), EncodePacket(SampleAck())).ok());
  EXPECT_EQ(receiver.stats().packets_refused, 2u);
  EXPECT_FALSE(receiver.NextTimer().has_value()) << "nothing to acknowledge";
}

TEST(Arq, EfficiencyOnALossFreeHalfDuplexChannel) {
  const ModemConfig modem = Clean5400();
  auto medium = Medium::Create(modem, ImpairmentConfig{}, 12);
  ASSERT_TRUE(medium.ok());
  ArqSender sender(SenderConfig());
  ArqReceiver receiver(ReceiverConfig());
  const auto messages = Messages(40, 16384, 16384, 36000.0, 0.0, 13);
  const RunResult r = RunLink(*medium, sender, receiver, messages, Seconds(100000));
  ExpectExactlyOnceWithinTtl(messages, r);
  size_t bytes = 0;
  for (const auto& m : messages) bytes += m.bytes.size();
  const double efficiency =
      8.0 * static_cast<double>(bytes) / (modem.bitrate_bps * r.last_delivery.count());
  std::printf(
      "[ info ] loss-free 5,400 bps half duplex, 1,000 m, 2,048-byte packets, batches "
      "of 8: %zu application bytes in %.1f s: efficiency %.3f\n",
      bytes, r.last_delivery.count(), efficiency);
  EXPECT_GT(efficiency, 0.8);
  EXPECT_LE(efficiency, 1.0);
}

}  // namespace
}  // namespace fls::link
