// The vehicle killed at any moment and started again on its state directory: the messages it
// hands to the link over the whole mission are the uninterrupted run's, byte for byte, each
// once. Everything runs in virtual time; a kill is the object dropped at a chosen point of a
// step, and the link's journal is a fake that holds what was handed and not yet confirmed.
#include "fls/subsea/resumable_vehicle.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <optional>

#include "fls/common/envelope.h"
#include "fls/common/files.h"
#include "fls/common/framing.h"
#include "fls/common/link/transport.h"
#include "fls/common/recording.h"
#include "fls/testing/test_support.h"
#include "fls/testing/vehicle_commands.h"

namespace fls::subsea {
namespace {

using Outbox = ResumableVehicle::Outbox;

// One thing the vessel, the ping timer or the status timer does, at a fixed mission time.
struct Event {
  enum class Kind { kPing, kCommand, kStatus };
  Kind kind = Kind::kPing;
  double now_s = 0.0;     // kCommand, kStatus.
  wire::Command command;  // kCommand.
};

struct Scenario {
  config::SubseaConfig config;
  std::vector<Event> script;
};

using test::CommandBytes;
using test::LatLon;
using test::SetRange;

wire::Command GoBack(uint64_t id) { return test::GoBack(id, 3, 2); }

wire::Command RequestDetail(uint64_t id) {
  const geo::LatLon a = LatLon(-4, 2), b = LatLon(4, 10);
  wire::Command c;
  c.set_id(id);
  auto* box = c.mutable_request_detail()->mutable_box();
  box->set_min_lat_deg(a.lat_deg);
  box->set_min_lon_deg(a.lon_deg);
  box->set_max_lat_deg(b.lat_deg);
  box->set_max_lon_deg(b.lon_deg);
  return c;
}

constexpr size_t kDetailPing = 25;

// Every ping up to `pings`, a status after every seventh and two after the last, and
// `commands` (before the ping they name). Commands and statuses come half a ping before the
// ping they precede.
std::vector<Event> Script(double interval_s, size_t pings,
                          const std::vector<std::pair<size_t, wire::Command>>& commands) {
  std::vector<Event> s;
  auto before = [&](size_t ping) { return (static_cast<double>(ping) - 0.5) * interval_s; };
  for (size_t k = 0; k < pings; ++k) {
    for (const auto& [at, c] : commands) {
      if (at == k) s.push_back({Event::Kind::kCommand, before(k), c});
    }
    s.push_back({Event::Kind::kPing, 0.0, {}});
    if (k % 7 == 6) s.push_back({Event::Kind::kStatus, before(k + 1), {}});
  }
  for (size_t i = 0; i < 2; ++i) s.push_back({Event::Kind::kStatus, before(pings + i), {}});
  return s;
}

// A recording of `frames` synthetic pings (speckle drawn from `seed`, the sonar going north at
// 1.5 m/s on DGPS): a mission that costs nothing to start, unlike the simulator's seabed.
std::string WriteRecording(const std::string& path, uint64_t seed, int frames) {
  RecordingHeader header;
  header.writer = "resumable_vehicle_test";
  auto writer = RecordingWriter::Create(path, header);
  EXPECT_OK(writer);
  cv::RNG rng(seed);
  for (int k = 0; k < frames; ++k) {
    SonarFrame f;
    f.ping_id = static_cast<uint64_t>(k);
    f.timestamp_s = 0.1 * k;
    f.image.create(128, 64, CV_8UC1);
    rng.fill(f.image, cv::RNG::UNIFORM, 0, 256);
    for (int b = 0; b < 64; ++b) f.bearings_deg.push_back(-45.0 + 90.0 * b / 63.0);
    f.range_start_m = 1.0;
    f.range_resolution_m = 0.2;
    f.settings.range_m = f.range_max_m();
    NavSample n;
    n.y_m = 0.15 * k;
    const geo::LatLon ll = LatLon(n.x_m, n.y_m);
    n.lat_deg = ll.lat_deg;
    n.lon_deg = ll.lon_deg;
    n.speed_mps = 1.5;
    n.altitude_m = 3.0;
    n.source = NavSource::kDgps;
    n.position_stddev_m = 0.5;
    f.nav = n;
    f.sonar_model = "synthetic";
    EXPECT_OK(writer->Append(f));
  }
  EXPECT_OK(writer->Close());
  return path;
}

constexpr int kRecordingFrames = 60;

// A recording replayed: partials every 10 pings, a set_range (refused: a recording cannot be
// steered) and a request_detail (a detail mosaic and its ack).
Scenario RecordingMission(const std::string& dir, const std::string& state_dir, uint64_t seed = 1) {
  Scenario s;
  s.config.set_input(WriteRecording(dir + "/mission.flsrec", seed, kRecordingFrames));
  s.config.mutable_partials()->set_every_frames(10);
  s.config.mutable_atr()->set_send_threshold(0);
  s.config.set_state_dir(state_dir);
  // And the ping that finds the end, which publishes the last partial.
  s.script =
      Script(0.1, kRecordingFrames + 1, {{3, SetRange(1, 20)}, {kDetailPing, RequestDetail(2)}});
  return s;
}

// The simulator, steered: a set_range before ping 3 (executed on ping 3), a GO BACK before ping
// 5 (its second look lasts until ping 158, the mission ping 276), the request_detail before
// ping 25, and the vessel repeating the GO BACK before ping 62.
Scenario SimulatedMission(const std::string& state_dir) {
  Scenario s;
  s.config.mutable_sim()->set_frames(80);
  s.config.mutable_sim()->set_beams(64);
  s.config.mutable_sim()->set_samples(128);
  s.config.mutable_sim()->set_range_m(30);
  s.config.mutable_sim()->set_ping_rate_hz(1);
  s.config.mutable_partials()->set_every_frames(10);
  s.config.mutable_atr()->set_send_threshold(0);
  s.config.set_state_dir(state_dir);
  s.script = Script(
      1.0, 280,
      {{3, SetRange(1, 25)}, {5, GoBack(2)}, {kDetailPing, RequestDetail(3)}, {62, GoBack(2)}});
  return s;
}

// The link under the vehicle: what was handed to it, in order; the first `confirmed` of them
// the far end has confirmed, so its journal no longer holds them.
struct FakeLink {
  std::vector<std::vector<uint8_t>> handed;
  size_t confirmed = 0;
  std::vector<std::vector<uint8_t>> Pending() const {
    return {handed.begin() + static_cast<std::ptrdiff_t>(confirmed), handed.end()};
  }
  void Hand(Outbox& out) {
    for (auto& m : out) handed.push_back(std::move(m));
    out.clear();
  }
};

// Makes event `e` on `v`; its messages go to `out`.
void Make(ResumableVehicle& v, const Event& e, Outbox* out) {
  switch (e.kind) {
    case Event::Kind::kPing:
      ASSERT_OK(v.Ping(std::nullopt, out));
      break;
    case Event::Kind::kCommand:
      ASSERT_OK(v.HandleMessage(CommandBytes(e.command), e.now_s, out));
      break;
    case Event::Kind::kStatus:
      ASSERT_OK(v.MakeStatus(e.now_s, 0, 0, out));
      break;
  }
}

// Runs events [from, to) as SubseaApp does: make, hand to the link, Handed(). Returns where a
// restart after `to` resumes: after the last event the vehicle recorded (a command, a status, a
// ping that made messages), or `resume_from` if none was.
size_t RunEvents(ResumableVehicle& v, const std::vector<Event>& script, size_t from, size_t to,
                 FakeLink* link, size_t resume_from) {
  for (size_t i = from; i < to; ++i) {
    Outbox out;
    Make(v, script[i], &out);
    if (script[i].kind != Event::Kind::kPing || !out.empty()) resume_from = i + 1;
    link->Hand(out);
    EXPECT_OK(v.Handed());
  }
  return resume_from;
}

std::unique_ptr<ResumableVehicle> Open(const config::SubseaConfig& c, const FakeLink& link) {
  EXPECT_OK(ValidateConfig(c));
  auto v = ResumableVehicle::Open(c, link.Pending());
  EXPECT_OK(v);
  return v.ok() ? std::move(v).value() : nullptr;
}

// The mission uninterrupted, without a state directory.
FakeLink Uninterrupted(Scenario s) {
  s.config.clear_state_dir();
  auto v = Open(s.config, {});
  FakeLink link;
  if (!v) return link;
  RunEvents(*v, s.script, 0, s.script.size(), &link, 0);
  EXPECT_FALSE(v->durable());
  EXPECT_TRUE(v->vehicle().mission_complete());
  return link;
}

size_t PingsBefore(const std::vector<Event>& script, size_t index) {
  return static_cast<size_t>(
      std::count_if(script.begin(), script.begin() + static_cast<std::ptrdiff_t>(index),
                    [](const Event& e) { return e.kind == Event::Kind::kPing; }));
}

size_t IndexOfPing(const std::vector<Event>& script, size_t ping) {
  size_t seen = 0;
  for (size_t i = 0; i < script.size(); ++i) {
    if (script[i].kind == Event::Kind::kPing && seen++ == ping) return i;
  }
  return script.size();
}

std::string KindOf(const std::vector<uint8_t>& bytes) {
  auto env = ParseEnvelope(bytes);
  return env.ok() ? KindName(env->kind()) : "garbage";
}

void ExpectSameMessages(const FakeLink& got, const FakeLink& want, const std::string& what) {
  EXPECT_EQ(got.handed.size(), want.handed.size()) << what;
  for (size_t i = 0; i < std::min(got.handed.size(), want.handed.size()); ++i) {
    ASSERT_EQ(got.handed[i], want.handed[i])
        << what << ": message " << i << " is a " << KindOf(got.handed[i])
        << ", the uninterrupted run's a " << KindOf(want.handed[i]);
  }
}

TEST(ResumableVehicle, KilledAfterAnyStepItHandsTheLinkTheUninterruptedRunsMessagesEachOnce) {
  const std::string dir = test::TempDir("resume");
  const Scenario s = RecordingMission(dir, dir + "/state");
  const FakeLink want = Uninterrupted(s);
  // One mission, killed five times after a whole step, when the far end had confirmed all it
  // was sent: after the first ping (nothing recorded yet), inside a partial (the pings since the
  // last record are made again), after the request_detail, after ping 40, and at the end.
  const std::vector<size_t> kills = {IndexOfPing(s.script, 0) + 1, IndexOfPing(s.script, 14) + 1,
                                     IndexOfPing(s.script, kDetailPing),
                                     IndexOfPing(s.script, 40) + 1, s.script.size()};
  FakeLink link;
  size_t resume_from = 0;
  for (const size_t kill : kills) {
    auto v = Open(s.config, link);
    ASSERT_NE(v, nullptr);
    EXPECT_TRUE(v->TakeUnsent().empty()) << "restarted at event " << resume_from;
    EXPECT_EQ(v->pings(), PingsBefore(s.script, resume_from));
    EXPECT_DOUBLE_EQ(v->next_ping_s(), 0.1 * static_cast<double>(v->pings()));
    resume_from = RunEvents(*v, s.script, resume_from, kill, &link, resume_from);
    link.confirmed = link.handed.size();
  }
  auto v = Open(s.config, link);
  EXPECT_TRUE(v->vehicle().mission_complete());
  EXPECT_GT(v->resume_report().steps, 10u);
  EXPECT_EQ(v->resume_report().pings, kRecordingFrames + 1u);
  EXPECT_EQ(v->mission_time_s(), s.script.back().now_s);
  RunEvents(*v, s.script, resume_from, s.script.size(), &link, resume_from);
  ExpectSameMessages(link, want, "killed five times");
}

TEST(ResumableVehicle, KilledWhileAStepsMessagesGoToTheLinkItSendsOnlyThoseTheJournalLacks) {
  const std::string dir = test::TempDir("resume");
  const Scenario s = RecordingMission(dir, dir + "/state");
  const FakeLink want = Uninterrupted(s);
  const std::string log = dir + "/state/mission.log";
  // One mission killed four times in the middle of a step, after its record: ping 19's partial
  // mosaic before it went to the link; the request_detail after its detail mosaic went and
  // before its ack; ping 29's partial after it went, before the log said so; and ping 39's
  // while its record was being written (torn: nothing of the step reached the link).
  struct Kill {
    size_t at;
    size_t handed;  // How many of the step's messages reached the link's journal.
    bool torn;
  };
  const std::vector<Kill> kills = {{IndexOfPing(s.script, 19), 0, false},
                                   {IndexOfPing(s.script, kDetailPing) - 1, 1, false},
                                   {IndexOfPing(s.script, 29), SIZE_MAX, false},
                                   {IndexOfPing(s.script, 39), 0, true}};
  FakeLink link;
  size_t resume_from = 0;
  size_t unsent_expected = 0;
  for (const Kill& k : kills) {
    auto v = Open(s.config, link);
    ASSERT_NE(v, nullptr);
    EXPECT_EQ(v->pings(), PingsBefore(s.script, resume_from));
    Outbox unsent = v->TakeUnsent();
    EXPECT_EQ(unsent.size(), unsent_expected) << "before event " << k.at;
    EXPECT_EQ(v->resume_report().unsent, unsent_expected);
    link.Hand(unsent);
    ASSERT_OK(v->Handed());
    resume_from = RunEvents(*v, s.script, resume_from, k.at, &link, resume_from);
    link.confirmed = link.handed.size();  // The far end has everything before the step.
    const auto size = std::filesystem::file_size(log);
    Outbox out;
    Make(*v, s.script[k.at], &out);
    ASSERT_GE(out.size(), k.at == kills[1].at ? 2u : 1u) << "event " << k.at;
    const size_t handed = std::min(k.handed, out.size());
    unsent_expected = k.torn ? 0 : out.size() - handed;
    out.resize(handed);
    link.Hand(out);
    v.reset();  // Killed before Handed().
    if (k.torn) {
      std::filesystem::resize_file(log, size + 9);
    } else {
      resume_from = k.at + 1;
    }
  }
  auto v = Open(s.config, link);
  EXPECT_NE(v->resume_report().note.find("torn last record"), std::string::npos)
      << v->resume_report().note;
  EXPECT_TRUE(v->TakeUnsent().empty());
  EXPECT_EQ(v->pings(), 35u);  // Back to the last record, the status after ping 34.
  EXPECT_EQ(v->pings(), PingsBefore(s.script, resume_from));
  RunEvents(*v, s.script, resume_from, s.script.size(), &link, resume_from);
  ExpectSameMessages(link, want, "killed mid-step");
}

// The payloads of the acks of command `id`, in order.
std::vector<wire::CommandAck> AcksOf(const FakeLink& link, uint64_t id) {
  std::vector<wire::CommandAck> acks;
  for (const auto& b : link.handed) {
    auto env = ParseEnvelope(b);
    wire::CommandAck ack;
    if (env.ok() && env->kind() == wire::KIND_COMMAND_ACK && ParsePayload(*env, &ack).ok() &&
        ack.command_id() == id) {
      acks.push_back(ack);
    }
  }
  return acks;
}

TEST(ResumableVehicle, AGoBackInProgressAtTheKillIsFlownOnAndItsRepeatIsAnsweredNotFlownAgain) {
  const std::string dir = test::TempDir("resume");
  const Scenario s = SimulatedMission(dir + "/state");
  const FakeLink want = Uninterrupted(s);
  // Killed after the set_range was accepted and before the ping that applies it, then in the
  // middle of the GO BACK's second look; the vessel repeats the GO BACK after that restart.
  const size_t set_range = IndexOfPing(s.script, 3) - 1;
  const size_t second_look = IndexOfPing(s.script, 60) + 1;
  FakeLink link;
  size_t resume_from = 0;
  for (const size_t kill : {set_range + 1, second_look}) {
    auto v = Open(s.config, link);
    ASSERT_NE(v, nullptr);
    resume_from = RunEvents(*v, s.script, resume_from, kill, &link, resume_from);
    if (kill == second_look) {
      EXPECT_TRUE(v->vehicle().simulator()->on_detour()) << "the kill is in the second look";
    }
    link.confirmed = link.handed.size();
  }
  auto v = Open(s.config, link);
  EXPECT_TRUE(v->vehicle().simulator()->on_detour());
  EXPECT_EQ(v->vehicle().executor().second_looks_pending(), 1u);
  RunEvents(*v, s.script, resume_from, s.script.size(), &link, resume_from);
  ExpectSameMessages(link, want, "killed twice");
  // Each command executed once: the set_range on ping 3, the GO BACK when its second look was
  // flown; the repeat answered with the ack the vehicle had given, nothing flown again.
  const auto go_back = AcksOf(link, 2);
  ASSERT_EQ(go_back.size(), 3u);
  EXPECT_FALSE(go_back[0].executed());
  EXPECT_EQ(go_back[1].SerializeAsString(), go_back[0].SerializeAsString());  // The repeat.
  EXPECT_TRUE(go_back[2].executed());
  const auto range = AcksOf(link, 1);
  ASSERT_EQ(range.size(), 2u);
  EXPECT_TRUE(range[1].executed());
  EXPECT_EQ(v->vehicle().counters().commands_executed, 3u);
  EXPECT_EQ(v->vehicle().counters().commands_duplicate, 1u);
}

TEST(ResumableVehicle, AFullStateDiskCutsTheLogAndTheMissionGoesOnWithTheSameMessages) {
  const std::string dir = test::TempDir("resume_full");
  const Scenario s = RecordingMission(dir, dir + "/state");
  const FakeLink want = Uninterrupted(s);
  FakeLink link;
  {
    auto v = Open(s.config, link);
    ASSERT_NE(v, nullptr);
    const size_t half = IndexOfPing(s.script, 25);
    RunEvents(*v, s.script, 0, half, &link, 0);
    ASSERT_TRUE(v->durable());
    {
      // The disk fills: no record fits any more.
      test::FileSizeLimit full(std::filesystem::file_size(dir + "/state/mission.log"));
      RunEvents(*v, s.script, half, s.script.size(), &link, 0);
    }
    EXPECT_FALSE(v->durable());
    EXPECT_NE(v->resume_report().log_cut.find("mission.log"), std::string::npos)
        << v->resume_report().log_cut;
    EXPECT_TRUE(v->vehicle().mission_complete());
  }
  ExpectSameMessages(link, want, "the state disk full from ping 25");
  // The log was set aside, and a restart says it cannot resume rather than resuming wrongly.
  EXPECT_FALSE(std::filesystem::exists(dir + "/state/mission.log"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/state/mission.log.cut"));
  auto again = ResumableVehicle::Open(s.config, link.Pending());
  ASSERT_FALSE(again.ok());
  EXPECT_NE(again.status().message().find("mission.log.cut"), std::string::npos)
      << again.status().message();
  EXPECT_NE(again.status().message().find("Move the state directory away"), std::string::npos)
      << again.status().message();
}

Scenario WithSnapshots(Scenario s, double interval_s) {
  s.config.set_snapshot_interval_s(interval_s);
  return s;
}

TEST(ResumableVehicle, WithSnapshotsARestartReplaysOnlyTheStepsSinceTheLastOneAndLosesNothing) {
  const std::string dir = test::TempDir("resume_snapshot");
  // A snapshot every second of mission time: every 10 pings.
  const Scenario s = WithSnapshots(RecordingMission(dir, dir + "/state"), 1.0);
  const FakeLink want = Uninterrupted(s);
  const std::vector<size_t> kills = {IndexOfPing(s.script, 14) + 1,
                                     IndexOfPing(s.script, kDetailPing),
                                     IndexOfPing(s.script, 47) + 1, s.script.size()};
  FakeLink link;
  size_t resume_from = 0;
  bool first = true;
  for (const size_t kill : kills) {
    auto v = Open(s.config, link);
    ASSERT_NE(v, nullptr);
    const ResumeReport& r = v->resume_report();
    EXPECT_EQ(r.snapshot_note, "");
    if (!first) {
      EXPECT_TRUE(r.from_snapshot) << "restarted at event " << resume_from;
      EXPECT_GT(r.snapshot_steps, 0u);
      // At most the 10 pings since the snapshot, and the records among them.
      EXPECT_LE(r.pings, 11u) << "restarted at event " << resume_from;
      EXPECT_LE(r.steps, 6u) << "restarted at event " << resume_from;
    }
    EXPECT_EQ(v->pings(), PingsBefore(s.script, resume_from));
    resume_from = RunEvents(*v, s.script, resume_from, kill, &link, resume_from);
    EXPECT_GT(v->snapshot_stats().written, 0u);
    EXPECT_EQ(v->snapshot_stats().failed, 0u);
    link.confirmed = link.handed.size();
    first = false;
  }
  ExpectSameMessages(link, want, "killed four times, resumed from snapshots");
}

TEST(ResumableVehicle, WithSnapshotsAVehicleKilledOnItsSecondLookResumesOnItFromTheSnapshot) {
  const std::string dir = test::TempDir("resume_snapshot");
  const Scenario s = WithSnapshots(SimulatedMission(dir + "/state"), 20.0);
  const FakeLink want = Uninterrupted(s);
  const size_t second_look = IndexOfPing(s.script, 60) + 1;
  FakeLink link;
  size_t resume_from = 0;
  for (const size_t kill : {IndexOfPing(s.script, 3), second_look, IndexOfPing(s.script, 200)}) {
    auto v = Open(s.config, link);
    ASSERT_NE(v, nullptr);
    if (resume_from == second_look) {
      EXPECT_TRUE(v->resume_report().from_snapshot);
      EXPECT_TRUE(v->vehicle().simulator()->on_detour());
      EXPECT_EQ(v->vehicle().executor().second_looks_pending(), 1u);
    }
    resume_from = RunEvents(*v, s.script, resume_from, kill, &link, resume_from);
    link.confirmed = link.handed.size();
  }
  auto v = Open(s.config, link);
  EXPECT_TRUE(v->resume_report().from_snapshot);
  EXPECT_LE(v->resume_report().pings, 21u);
  RunEvents(*v, s.script, resume_from, s.script.size(), &link, resume_from);
  ExpectSameMessages(link, want, "killed three times, resumed from snapshots");
}

TEST(ResumableVehicle, ADamagedSnapshotIsSetAsideSayingWhyAndTheWholeLogIsReplayed) {
  const std::string dir = test::TempDir("resume_snapshot");
  const Scenario s = WithSnapshots(RecordingMission(dir, dir + "/state"), 1.0);
  const FakeLink want = Uninterrupted(s);
  const std::string path = dir + "/state/mission.snapshot";
  FakeLink link;
  const size_t kill = IndexOfPing(s.script, 40) + 1;
  size_t resume_from = 0;
  {
    auto v = Open(s.config, link);
    ASSERT_NE(v, nullptr);
    resume_from = RunEvents(*v, s.script, 0, kill, &link, 0);
    link.confirmed = link.handed.size();
  }
  auto bytes = ReadFileBytes(path);
  ASSERT_OK(bytes);
  (*bytes)[bytes->size() / 2] ^= 0x01;
  ASSERT_OK(WriteFileAtomic(path, *bytes));
  auto v = Open(s.config, link);
  ASSERT_NE(v, nullptr);
  const ResumeReport& r = v->resume_report();
  EXPECT_FALSE(r.from_snapshot);
  EXPECT_NE(r.snapshot_note.find("mission.snapshot: the body fails its CRC-32C"),
            std::string::npos)
      << r.snapshot_note;
  EXPECT_NE(r.snapshot_note.find("the whole mission log is replayed instead"), std::string::npos);
  EXPECT_EQ(r.pings, PingsBefore(s.script, resume_from));
  RunEvents(*v, s.script, resume_from, s.script.size(), &link, resume_from);
  ExpectSameMessages(link, want, "resumed past a damaged snapshot");
}

TEST(ResumableVehicle, ASnapshotAheadOfItsLogIsSetAside) {
  const std::string dir = test::TempDir("resume_snapshot");
  const Scenario s = WithSnapshots(RecordingMission(dir, dir + "/state"), 1.0);
  Scenario older = s;
  older.config.set_state_dir(dir + "/older");
  FakeLink link;
  size_t older_resume = 0;
  {
    auto v = Open(s.config, link);
    ASSERT_NE(v, nullptr);
    const size_t at = IndexOfPing(s.script, 22) + 1;
    older_resume = RunEvents(*v, s.script, 0, at, &link, 0);
    std::filesystem::copy(dir + "/state", dir + "/older");
    RunEvents(*v, s.script, at, IndexOfPing(s.script, 45), &link, 0);
  }
  std::filesystem::copy_file(dir + "/state/mission.snapshot", dir + "/older/mission.snapshot",
                             std::filesystem::copy_options::overwrite_existing);
  auto v = Open(older.config, {});
  ASSERT_NE(v, nullptr);
  EXPECT_FALSE(v->resume_report().from_snapshot);
  EXPECT_NE(v->resume_report().snapshot_note.find("steps, the log holds"), std::string::npos)
      << v->resume_report().snapshot_note;
  EXPECT_EQ(v->pings(), PingsBefore(s.script, older_resume));
}

TEST(ResumableVehicle, RefusesToResumeWhenTheReplayDiffersFromTheLog) {
  const std::string dir = test::TempDir("resume");
  const Scenario s = RecordingMission(dir, dir + "/state");
  FakeLink link;
  {
    auto v = Open(s.config, link);
    RunEvents(*v, s.script, 0, IndexOfPing(s.script, 20), &link, 0);
  }
  RecordingMission(dir, dir + "/state", 2);  // Another recording under the same name.
  auto v = ResumableVehicle::Open(s.config, link.Pending());
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().code(), Status::Code::kCorruption);
  EXPECT_NE(v.status().message().find(dir + "/state/mission.log: step 2 (ping, 9 pings before "
                                            "it, at 0.9 s): the replay made messages of ["),
            std::string::npos)
      << v.status().message();
  EXPECT_NE(v.status().message().find("the replay differs"), std::string::npos);
}

TEST(ResumableVehicle, RefusesALogThatLeftOutTheMessagesOfAPing) {
  const std::string dir = test::TempDir("resume");
  const Scenario s = RecordingMission(dir, dir + "/state");
  {
    // A log that says pings 0..14 made nothing: ping 9 publishes a partial.
    std::filesystem::create_directories(dir + "/state");
    auto log = MissionLog::Open(dir + "/state/mission.log");
    ASSERT_OK(log);
    ASSERT_OK((*log)->AppendHeader(MissionConfigOf(s.config).SerializeAsString()));
    MissionStep status;
    status.kind = MissionStep::Kind::kStatus;
    status.pings = 15;
    status.now_s = 1.45;
    ASSERT_OK((*log)->AppendStep(status));
  }
  auto v = ResumableVehicle::Open(s.config, {});
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().code(), Status::Code::kCorruption);
  EXPECT_NE(v.status().message().find(dir + "/state/mission.log: step 0 (status, 15 pings before "
                                            "it, at 1.45 s): ping 9 made 1 messages that the "
                                            "mission did not record"),
            std::string::npos)
      << v.status().message();
}

TEST(ResumableVehicle, RefusesTheLogOfAnotherMissionNamingTheField) {
  const std::string dir = test::TempDir("resume");
  const Scenario s = RecordingMission(dir, dir + "/state");
  {
    auto v = Open(s.config, {});
    FakeLink link;
    RunEvents(*v, s.script, 0, IndexOfPing(s.script, 12), &link, 0);
  }
  // The link's endpoint, the warp, the files written at exit and values set to their defaults
  // are not the mission's.
  config::SubseaConfig same = s.config;
  same.set_warp(20);
  same.mutable_link()->set_port(4321);
  same.set_stats_json(dir + "/stats.json");
  same.set_vehicle_id(1);
  EXPECT_OK(ResumableVehicle::Open(same, {}));
  config::SubseaConfig other = s.config;
  other.mutable_partials()->set_every_frames(20);
  auto v = ResumableVehicle::Open(other, {});
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().code(), Status::Code::kInvalidArgument);
  EXPECT_EQ(v.status().message(),
            dir +
                "/state/mission.log: the mission in it ran with another config (modified: "
                "partials.every_frames: 10 -> 20): restart with the same config, or give "
                "another state directory to start a new mission");
}

TEST(ResumableVehicle, ADamagedLogIsAnErrorNamingTheFileAndTheRecord) {
  const std::string dir = test::TempDir("resume");
  const Scenario s = RecordingMission(dir, dir + "/state");
  {
    auto v = Open(s.config, {});
    FakeLink link;
    RunEvents(*v, s.script, 0, IndexOfPing(s.script, 20), &link, 0);
  }
  const std::string log = dir + "/state/mission.log";
  auto bytes = ReadFileBytes(log);
  ASSERT_OK(bytes);
  const size_t header_end = DecodeFrame(*bytes, 1u << 20).consumed;
  ASSERT_GT(bytes->size(), header_end + 40);
  (*bytes)[header_end + 20] ^= 0x10;  // In the first step's body: its checksum fails.
  ASSERT_OK(WriteFileAtomic(log, *bytes));
  auto v = ResumableVehicle::Open(s.config, {});
  ASSERT_FALSE(v.ok());
  EXPECT_EQ(v.status().code(), Status::Code::kCorruption);
  EXPECT_NE(v.status().message().find(log + ": record 1 at byte " + std::to_string(header_end)),
            std::string::npos)
      << v.status().message();
  EXPECT_NE(v.status().message().find("move the state directory away"), std::string::npos);
}

TEST(MissionLog, IsRefusedToASecondVehicleWhileTheFirstHasIt) {
  const std::string dir = test::TempDir("resume");
  const Scenario s = RecordingMission(dir, dir + "/state");
  auto first = Open(s.config, {});
  ASSERT_NE(first, nullptr);
  auto second = ResumableVehicle::Open(s.config, {});
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), Status::Code::kUnavailable);
  EXPECT_EQ(second.status().message(),
            dir +
                "/state/mission.log: in use by another process (is an fls-subsea already "
                "running on this state directory?)");
  first.reset();  // Killed: the lock goes with it.
  EXPECT_OK(ResumableVehicle::Open(s.config, {}));
}

TEST(MissionLog, RecordsDecodeAsEncodedAndEveryTruncationIsRefused) {
  MissionStep message;
  message.kind = MissionStep::Kind::kMessage;
  message.pings = 1234;
  message.now_s = 123.4;
  message.message = {1, 2, 3, 4, 5};
  message.outputs = {DigestOf(message.message), {7, 0xfedcba9876543210ull}};
  MissionStep ping;
  ping.pings = 7;
  ping.now_s = 0.7;
  ping.set_backlog_bytes = 0;
  MissionStep status;
  status.kind = MissionStep::Kind::kStatus;
  status.status_backlog_bytes = 99;
  status.status_backlog_messages = 3;
  for (const MissionStep& s : {message, ping, status}) {
    MissionRecord r;
    r.step = s;
    const auto body = EncodeMissionRecord(r);
    auto back = DecodeMissionRecord(body);
    ASSERT_OK(back);
    EXPECT_TRUE(back->step == s);
    for (size_t n = 0; n < body.size(); ++n) {
      EXPECT_FALSE(DecodeMissionRecord(std::span(body).first(n)).ok()) << n << " bytes";
    }
  }
  MissionRecord header;
  header.type = MissionRecord::Type::kHeader;
  header.mission = "config bytes";
  auto back = DecodeMissionRecord(EncodeMissionRecord(header));
  ASSERT_OK(back);
  EXPECT_EQ(back->mission, "config bytes");
  auto bad = EncodeMissionRecord({});
  bad[1] = 9;
  EXPECT_EQ(DecodeMissionRecord(bad).status().message(),
            "mission record: step kind 9 is not ping, message or status at byte 1");
  bad = EncodeMissionRecord({});
  bad.push_back(0);
  EXPECT_EQ(DecodeMissionRecord(bad).status().message(),
            "mission record: 1 bytes after the record, which ends at byte 47");
}

TEST(LinkJournalPending, ListsTheEnvelopesTheTransportJournalsAsTheyWereSent) {
  const std::string dir = test::TempDir("resume");
  std::vector<std::vector<uint8_t>> sent;
  {
    link::TransportOptions o;
    o.state_dir = dir;
    auto t = link::Transport::Open(o, Seconds(0));
    ASSERT_OK(t);
    for (uint64_t id = 1; id <= 3; ++id) {
      wire::CommandAck ack;
      ack.set_command_id(id);
      sent.push_back(MakeEnvelope(1, kVesselId, id, wire::KIND_COMMAND_ACK, 1.0, ack));
      ASSERT_OK((*t)->Send(Seconds(1), link::MessageClass::kAck, sent.back()));
    }
  }  // As a kill leaves it.
  auto pending = LinkJournalPending(dir);
  ASSERT_OK(pending);
  EXPECT_EQ(*pending, sent);
  auto none = LinkJournalPending(dir + "/nothing");
  ASSERT_OK(none);
  EXPECT_TRUE(none->empty());
}

}  // namespace
}  // namespace fls::subsea
