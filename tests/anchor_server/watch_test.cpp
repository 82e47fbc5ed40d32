// WatchAnchors: the event journal on its own, and real streams over loopback gRPC. A stream must let
// a client that replays it hold exactly the server's anchors: no event lost, none duplicated, in
// commit order, with explicit RESYNC when it cannot continue, and resumable by sequence number.
#include <atomic>
#include <map>
#include <thread>

#include "spacevla/anchor_server/event_journal.hpp"
#include "test_support.hpp"

namespace spacevla::anchor_server::testing {
namespace {

using Type = v1::AnchorEvent::Type;

v1::AnchorEvent stage_event(v1::TaskStage stage) {
  v1::AnchorEvent e;
  e.set_type(v1::AnchorEvent::STAGE_CHANGED);
  e.set_stage(stage);
  return e;
}

// ---- the journal ----------------------------------------------------------------------------------------

TEST(EventJournalTest, NumbersEventsAndHandsOutWhatFollowsACursor) {
  EventJournal journal("run-1", 8);
  EXPECT_EQ(journal.last_sequence(), 0u);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(journal.append(stage_event(v1::POST_GRASP)), static_cast<uint64_t>(i + 1));
  std::vector<v1::AnchorEvent> out;
  ASSERT_EQ(journal.read_after(2, std::chrono::milliseconds(0), &out), EventJournal::Read::kEvents);
  ASSERT_EQ(out.size(), 3u);
  for (size_t i = 0; i < out.size(); ++i) {
    EXPECT_EQ(out[i].sequence(), 3 + i);
    EXPECT_EQ(out[i].stream_id(), "run-1");
  }
  out.clear();
  EXPECT_EQ(journal.read_after(5, std::chrono::milliseconds(0), &out), EventJournal::Read::kTimeout);
  EXPECT_TRUE(out.empty());
  EXPECT_TRUE(journal.can_resume_after(0));
  EXPECT_TRUE(journal.can_resume_after(5));
  EXPECT_FALSE(journal.can_resume_after(6)) << "a sequence the journal never issued";
}

TEST(EventJournalTest, AReaderBeyondTheHistoryIsToldItFellBehind) {
  EventJournal journal("run-1", 8);
  for (int i = 0; i < 20; ++i) journal.append(stage_event(v1::PRE_GRASP));
  std::vector<v1::AnchorEvent> out;
  EXPECT_EQ(journal.read_after(11, std::chrono::milliseconds(0), &out), EventJournal::Read::kFellBehind);
  EXPECT_TRUE(out.empty());
  EXPECT_FALSE(journal.can_resume_after(11));
  // The oldest kept event is 13 (20 - 8 + 1): a reader at 12 misses nothing.
  EXPECT_TRUE(journal.can_resume_after(12));
  ASSERT_EQ(journal.read_after(12, std::chrono::milliseconds(0), &out), EventJournal::Read::kEvents);
  EXPECT_EQ(out.size(), 8u);
  EXPECT_EQ(out.front().sequence(), 13u);
}

TEST(EventJournalTest, AClosedJournalDrainsBeforeItReportsTheClose) {
  EventJournal journal("run-1", 8);
  journal.append(stage_event(v1::PRE_GRASP));
  journal.append(stage_event(v1::POST_GRASP));
  journal.close_deleted();
  EXPECT_EQ(journal.append(stage_event(v1::PRE_GRASP)), 2u) << "nothing is appended after the close";
  std::vector<v1::AnchorEvent> out;
  ASSERT_EQ(journal.read_after(0, std::chrono::milliseconds(0), &out), EventJournal::Read::kEvents);
  EXPECT_EQ(out.size(), 2u);
  EXPECT_EQ(journal.read_after(2, std::chrono::milliseconds(0), &out), EventJournal::Read::kDeleted);
}

TEST(EventJournalTest, AnAppendWakesAWaitingReader) {
  EventJournal journal("run-1", 8);
  std::vector<v1::AnchorEvent> out;
  EventJournal::Read result = EventJournal::Read::kTimeout;
  // The reader waits far longer than the test takes: only the append can end its wait with events.
  std::thread reader([&] { result = journal.read_after(0, std::chrono::hours(1), &out); });
  journal.append(stage_event(v1::POST_GRASP));
  reader.join();
  EXPECT_EQ(result, EventJournal::Read::kEvents);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].stage(), v1::POST_GRASP);
}

// ---- streams --------------------------------------------------------------------------------------------

struct Watch {
  std::unique_ptr<Ctx> ctx = std::make_unique<Ctx>(60);
  std::unique_ptr<grpc::ClientReader<v1::AnchorEvent>> reader;

  bool read(v1::AnchorEvent* e) { return reader->Read(e); }
  Status finish() {
    v1::AnchorEvent e;
    while (reader->Read(&e)) {
    }
    return reader->Finish();
  }
  Status cancel() {
    ctx->TryCancel();
    return finish();
  }
};

Watch open_watch(v1::AnchorService::Stub& stub, const std::string& scene_id, const std::string& stream_id = "",
                 uint64_t resume_after = 0) {
  Watch w;
  v1::WatchAnchorsRequest req;
  req.set_scene_id(scene_id);
  req.set_stream_id(stream_id);
  req.set_resume_after_sequence(resume_after);
  w.reader = stub.WatchAnchors(w.ctx.get(), req);
  return w;
}

// Reads the opening snapshot up to SYNCED; returns the anchors it named (id -> anchor).
std::map<std::string, v1::Anchor> read_snapshot(Watch& w, v1::AnchorEvent* synced) {
  std::map<std::string, v1::Anchor> anchors;
  v1::AnchorEvent e;
  while (w.read(&e)) {
    if (e.type() == v1::AnchorEvent::SYNCED) {
      *synced = e;
      return anchors;
    }
    EXPECT_EQ(e.type(), v1::AnchorEvent::SNAPSHOT);
    anchors[e.anchor().anchor_id()] = e.anchor();
  }
  ADD_FAILURE() << "the stream ended before SYNCED";
  return anchors;
}

// A client's replica of the scene's anchors, kept by applying a stream's events.
struct Replica {
  std::map<std::string, v1::Anchor> anchors;
  uint64_t sequence = 0;
  std::string stream_id;
  bool in_snapshot = false;
  int resyncs = 0;
  std::string error;  // first inconsistency seen

  void apply(const v1::AnchorEvent& e) {
    auto fail = [&](const std::string& why) {
      if (error.empty()) error = why + " at sequence " + std::to_string(e.sequence());
    };
    switch (e.type()) {
      case v1::AnchorEvent::RESYNC:
        ++resyncs;
        anchors.clear();
        in_snapshot = true;
        break;
      case v1::AnchorEvent::SNAPSHOT:
        if (!anchors.emplace(e.anchor().anchor_id(), e.anchor()).second) fail("duplicate snapshot anchor");
        sequence = e.sequence();
        break;
      case v1::AnchorEvent::SYNCED:
        in_snapshot = false;
        sequence = e.sequence();
        stream_id = e.stream_id();
        break;
      default:
        if (e.sequence() != sequence + 1) fail("sequence jumped from " + std::to_string(sequence));
        sequence = e.sequence();
        if (e.type() == v1::AnchorEvent::CREATED && !anchors.emplace(e.anchor().anchor_id(), e.anchor()).second) {
          fail("created twice");
        }
        if (e.type() == v1::AnchorEvent::UPDATED) {
          if (!anchors.count(e.anchor().anchor_id())) fail("update of an unknown anchor");
          anchors[e.anchor().anchor_id()] = e.anchor();
        }
        if (e.type() == v1::AnchorEvent::DELETED && anchors.erase(e.anchor().anchor_id()) != 1) {
          fail("delete of an unknown anchor");
        }
    }
  }
};

std::map<std::string, double> radii(const std::map<std::string, v1::Anchor>& anchors) {
  std::map<std::string, double> out;
  for (const auto& [id, a] : anchors) out[id] = a.radius_m();
  return out;
}

std::map<std::string, double> listed_radii(Harness& h, const std::string& scene_id) {
  v1::ListAnchorsRequest req;
  req.set_scene_id(scene_id);
  v1::ListAnchorsResponse out;
  EXPECT_TRUE(h.ListAnchors(req, &out).ok());
  std::map<std::string, double> r;
  for (const v1::Anchor& a : out.anchors()) r[a.anchor_id()] = a.radius_m();
  return r;
}

v1::CreateAnchorRequest table_anchor(const std::string& scene_id, double x, double radius_m = 0.02) {
  v1::CreateAnchorRequest req;
  req.set_scene_id(scene_id);
  req.set_kind(v1::PLACE);
  req.set_radius_m(radius_m);
  req.mutable_explicit_pose()->set_parent_object_id("table");
  *req.mutable_explicit_pose()->mutable_t_parent_anchor() = pose_at(x, 0.0, 0.0);
  return req;
}

// Step k of a create / update / delete mix over the anchors in `ids` (a table anchor at x): creates
// while fewer than `keep` exist and on every third step, otherwise updates a radius or deletes the
// newest. Each successful step is one change in the scene's history.
Status mixed_change(v1::AnchorService::Stub& stub, const std::string& scene_id, int k, double x, size_t keep,
                    std::vector<std::string>* ids) {
  Ctx ctx;
  v1::Anchor a;
  if (ids->size() < keep || k % 3 == 0) {
    const Status s = stub.CreateAnchor(&ctx, table_anchor(scene_id, x), &a);
    if (s.ok()) ids->push_back(a.anchor_id());
    return s;
  }
  if (k % 3 == 1) {
    v1::UpdateAnchorRequest up;
    up.set_anchor_id((*ids)[static_cast<size_t>(k) % ids->size()]);
    up.set_radius_m(0.01 + 1e-5 * k);
    return stub.UpdateAnchor(&ctx, up, &a);
  }
  v1::DeleteAnchorRequest del;
  del.set_anchor_id(ids->back());
  v1::DeleteAnchorResponse out;
  const Status s = stub.DeleteAnchor(&ctx, del, &out);
  if (s.ok()) ids->pop_back();
  return s;
}

TEST_F(ServerTest, WatchAnchorsSnapshotThenEveryChangeInOrder) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  ASSERT_TRUE(h().create_standard_scene("other"));
  v1::Anchor first;
  ASSERT_TRUE(h().grasp_on_handle("s", &first).ok());

  Watch w = open_watch(h().stub(), "s");
  v1::AnchorEvent e;
  ASSERT_TRUE(w.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::SNAPSHOT);
  EXPECT_EQ(e.anchor().SerializeAsString(), first.SerializeAsString());
  EXPECT_EQ(e.stage(), v1::PRE_GRASP);
  EXPECT_EQ(e.sequence(), 1u) << "the snapshot includes the one change so far (the create)";
  const std::string stream_id = e.stream_id();
  EXPECT_FALSE(stream_id.empty());
  ASSERT_TRUE(w.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::SYNCED);
  EXPECT_EQ(e.sequence(), 1u);

  // Events of another scene are not sent on this stream.
  v1::Anchor elsewhere;
  ASSERT_TRUE(h().place_on_table("other", &elsewhere).ok());

  v1::Anchor second;
  ASSERT_TRUE(h().place_on_table("s", &second).ok());
  ASSERT_TRUE(w.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::CREATED);
  EXPECT_EQ(e.anchor().SerializeAsString(), second.SerializeAsString());
  EXPECT_EQ(e.sequence(), 2u);
  EXPECT_EQ(e.stream_id(), stream_id);

  v1::UpdateAnchorRequest up;
  up.set_anchor_id(second.anchor_id());
  up.set_radius_m(0.04);
  v1::Anchor updated;
  ASSERT_TRUE(h().UpdateAnchor(up, &updated).ok());
  ASSERT_TRUE(w.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::UPDATED);
  EXPECT_EQ(e.anchor().radius_m(), 0.04);
  EXPECT_EQ(e.sequence(), 3u);

  v1::SetStageRequest stage;
  stage.set_scene_id("s");
  stage.set_stage(v1::POST_GRASP);
  v1::Scene scene;
  ASSERT_TRUE(h().SetStage(stage, &scene).ok());
  ASSERT_TRUE(w.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::STAGE_CHANGED);
  EXPECT_EQ(e.stage(), v1::POST_GRASP);
  EXPECT_FALSE(e.has_anchor());
  EXPECT_EQ(e.sequence(), 4u);

  v1::DeleteAnchorRequest del;
  del.set_anchor_id(first.anchor_id());
  v1::DeleteAnchorResponse del_out;
  ASSERT_TRUE(h().DeleteAnchor(del, &del_out).ok());
  ASSERT_TRUE(w.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::DELETED);
  EXPECT_EQ(e.anchor().anchor_id(), first.anchor_id());
  EXPECT_EQ(e.anchor().scene_id(), "s");
  EXPECT_EQ(e.sequence(), 5u);

  EXPECT_EQ(w.cancel().error_code(), StatusCode::CANCELLED);
}

TEST_F(ServerTest, WatchAnchorsSnapshotHasOneEventPerAnchorThenSynced) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) {
    v1::Anchor a;
    ASSERT_TRUE(h().place_on_table("s", &a).ok());
    ids.push_back(a.anchor_id());
  }
  Watch w = open_watch(h().stub(), "s");
  std::vector<std::string> got;
  v1::AnchorEvent e;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(w.read(&e));
    EXPECT_EQ(e.type(), v1::AnchorEvent::SNAPSHOT);
    EXPECT_EQ(e.sequence(), 3u) << "snapshot events carry the last change they include";
    got.push_back(e.anchor().anchor_id());
  }
  EXPECT_EQ(got, ids) << "creation order";
  ASSERT_TRUE(w.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::SYNCED);
  // An empty scene's stream opens with SYNCED alone.
  ASSERT_TRUE(h().create_standard_scene("empty"));
  Watch empty = open_watch(h().stub(), "empty");
  ASSERT_TRUE(empty.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::SYNCED);
  EXPECT_EQ(e.sequence(), 0u);
  w.cancel();
  empty.cancel();
}

TEST_F(ServerTest, WatchAnchorsUnknownSceneIsNotFound) {
  Watch w = open_watch(h().stub(), "nope");
  EXPECT_STATUS(w.finish(), StatusCode::NOT_FOUND, "scene_id");
}

TEST_F(ServerTest, WatchAnchorsResumesFromASequenceNumber) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::Anchor a;
  ASSERT_TRUE(h().grasp_on_handle("s", &a).ok());
  Watch w = open_watch(h().stub(), "s");
  v1::AnchorEvent synced;
  read_snapshot(w, &synced);
  w.cancel();
  // Changes while the client is away ...
  std::vector<std::string> created;
  for (int i = 0; i < 3; ++i) {
    v1::Anchor b;
    ASSERT_TRUE(h().CreateAnchor(table_anchor("s", 0.01 * i), &b).ok());
    created.push_back(b.anchor_id());
  }
  // ... arrive, exactly those and in order, when it resumes after the last event it applied.
  Watch resumed = open_watch(h().stub(), "s", synced.stream_id(), synced.sequence());
  v1::AnchorEvent e;
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(resumed.read(&e));
    EXPECT_EQ(e.type(), v1::AnchorEvent::CREATED) << "no snapshot on a resume";
    EXPECT_EQ(e.anchor().anchor_id(), created[static_cast<size_t>(i)]);
    EXPECT_EQ(e.sequence(), synced.sequence() + 1 + static_cast<uint64_t>(i));
  }
  resumed.cancel();
  // A stream id from another run (or a re-created scene) cannot be resumed: RESYNC + snapshot.
  Watch foreign = open_watch(h().stub(), "s", "not-this-run", 2);
  ASSERT_TRUE(foreign.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::RESYNC);
  EXPECT_EQ(e.stream_id(), synced.stream_id());
  EXPECT_EQ(read_snapshot(foreign, &synced).size(), 4u);
  EXPECT_EQ(synced.sequence(), 4u);
  foreign.cancel();
  // Neither can a sequence number this scene never reached.
  Watch future = open_watch(h().stub(), "s", synced.stream_id(), 99);
  ASSERT_TRUE(future.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::RESYNC);
  future.cancel();
}

TEST(WatchHistoryTest, AResumeOlderThanTheHistoryGetsResyncAndAFreshSnapshot) {
  TempDir dir;
  HarnessOptions options;
  options.watch_history_events = 8;
  Harness h(dir.file("anchors.db"), options);
  ASSERT_TRUE(h.create_standard_scene("s"));
  Watch w = open_watch(h.stub(), "s");
  v1::AnchorEvent synced;
  read_snapshot(w, &synced);
  w.cancel();
  for (int i = 0; i < 20; ++i) {
    v1::Anchor b;
    ASSERT_TRUE(h.CreateAnchor(table_anchor("s", 0.01 * i), &b).ok());
  }
  Watch resumed = open_watch(h.stub(), "s", synced.stream_id(), synced.sequence());
  Replica replica;
  v1::AnchorEvent e;
  ASSERT_TRUE(resumed.read(&e));
  EXPECT_EQ(e.type(), v1::AnchorEvent::RESYNC) << "12 of the 20 missed events are gone: the client must be told";
  replica.apply(e);
  while (replica.in_snapshot && resumed.read(&e)) replica.apply(e);
  EXPECT_EQ(replica.sequence, 20u);
  EXPECT_EQ(radii(replica.anchors), listed_radii(h, "s"));
  resumed.cancel();
}

// A client that stops reading while thousands of changes happen (its server thread blocks in Write
// once gRPC's flow-control window is full, and the scene's history moves past it) still ends up with
// exactly the server's anchors, whichever way the server caught it up.
TEST(WatchHistoryTest, ASlowReaderThatFallsBehindEndsWithTheServersAnchors) {
  TempDir dir;
  HarnessOptions options;
  options.watch_history_events = 16;
  Harness h(dir.file("anchors.db"), options);
  ASSERT_TRUE(h.create_standard_scene("s"));
  Watch w = open_watch(h.stub(), "s");
  Replica replica;
  v1::AnchorEvent e;
  ASSERT_TRUE(w.read(&e));
  replica.apply(e);  // SYNCED of the empty scene
  std::vector<std::string> ids;
  for (int i = 0; i < 1500; ++i) ASSERT_TRUE(mixed_change(h.stub(), "s", i, 1e-4 * i, 40, &ids).ok()) << i;
  const uint64_t last = 1500;
  while (replica.sequence < last && w.read(&e)) replica.apply(e);
  EXPECT_EQ(replica.error, "");
  EXPECT_EQ(replica.sequence, last);
  EXPECT_EQ(radii(replica.anchors), listed_radii(h, "s"));
  w.cancel();
}

// N watchers x concurrent creates / updates / deletes, then DeleteScene: every watcher sees every
// change once, in order, then every DELETED event, then NOT_FOUND.
TEST_F(ServerTest, ManyWatchersUnderLoadLoseNothing) {
  constexpr int kWatchers = 4, kWriters = 2, kOpsPerWriter = 150;
  for (int round = 0; round < 3; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    const std::string scene = "load" + std::to_string(round);
    ASSERT_TRUE(h().create_standard_scene(scene));
    std::vector<Watch> watches;
    for (int i = 0; i < kWatchers; ++i) watches.push_back(open_watch(h().stub(), scene));
    std::vector<Replica> replicas(kWatchers);
    std::vector<std::map<std::string, double>> before_delete(kWatchers);
    std::vector<Status> finished(kWatchers);
    std::atomic<uint64_t> last_change{0};  // set once the writers are done, before DeleteScene
    std::vector<std::thread> readers;
    for (int i = 0; i < kWatchers; ++i) {
      readers.emplace_back([&, i] {
        v1::AnchorEvent e;
        Replica& r = replicas[static_cast<size_t>(i)];
        while (watches[static_cast<size_t>(i)].read(&e)) {
          // last_change is stored before DeleteScene is called, so it is set by the time the
          // scene's first DELETED event (sequence last_change + 1) can arrive.
          const uint64_t target = last_change.load();
          if (target != 0 && e.sequence() == target + 1) before_delete[static_cast<size_t>(i)] = radii(r.anchors);
          r.apply(e);
        }
        finished[static_cast<size_t>(i)] = watches[static_cast<size_t>(i)].reader->Finish();
      });
    }
    std::atomic<int> changes{0};
    std::vector<std::thread> writers;
    for (int wi = 0; wi < kWriters; ++wi) {
      writers.emplace_back([&, wi] {
        auto stub = v1::AnchorService::NewStub(h().channel());
        std::vector<std::string> mine;
        for (int k = 0; k < kOpsPerWriter; ++k) {
          if (mixed_change(*stub, scene, k, 0.001 * k + 0.1 * wi, 5, &mine).ok()) ++changes;
        }
      });
    }
    for (std::thread& t : writers) t.join();
    const std::map<std::string, double> expected = listed_radii(h(), scene);
    ASSERT_EQ(changes.load(), kWriters * kOpsPerWriter) << "every write succeeded";
    last_change = static_cast<uint64_t>(changes.load());
    v1::DeleteSceneRequest del;
    del.set_scene_id(scene);
    v1::DeleteSceneResponse resp;
    ASSERT_TRUE(h().DeleteScene(del, &resp).ok());
    for (std::thread& t : readers) t.join();
    for (int i = 0; i < kWatchers; ++i) {
      SCOPED_TRACE("watcher " + std::to_string(i));
      const Replica& r = replicas[static_cast<size_t>(i)];
      EXPECT_EQ(r.error, "");
      EXPECT_EQ(r.resyncs, 0);
      EXPECT_EQ(r.sequence, last_change.load() + expected.size()) << "every change, then one DELETED per anchor";
      EXPECT_TRUE(r.anchors.empty());
      EXPECT_EQ(before_delete[static_cast<size_t>(i)], expected) << "the replica before DeleteScene's events";
      EXPECT_STATUS(finished[static_cast<size_t>(i)], StatusCode::NOT_FOUND, "was deleted");
    }
  }
}

TEST_F(ServerTest, DeletingASceneSendsEveryDeletedEventToEveryWatcher) {
  // The race an outside tester found: the scene vanished before its DELETED events were read.
  for (int round = 0; round < 10; ++round) {
    const std::string scene = "s" + std::to_string(round);
    ASSERT_TRUE(h().create_standard_scene(scene));
    std::vector<std::string> ids;
    for (int i = 0; i < 20; ++i) {
      v1::Anchor a;
      ASSERT_TRUE(h().CreateAnchor(table_anchor(scene, 0.005 * i), &a).ok());
      ids.push_back(a.anchor_id());
    }
    std::vector<Watch> watches;
    for (int i = 0; i < 3; ++i) {
      watches.push_back(open_watch(h().stub(), scene));
      v1::AnchorEvent synced;
      EXPECT_EQ(read_snapshot(watches.back(), &synced).size(), 20u);
    }
    v1::DeleteSceneRequest del;
    del.set_scene_id(scene);
    v1::DeleteSceneResponse resp;
    ASSERT_TRUE(h().DeleteScene(del, &resp).ok());
    for (Watch& w : watches) {
      std::vector<std::string> deleted;
      v1::AnchorEvent e;
      while (w.read(&e)) {
        EXPECT_EQ(e.type(), v1::AnchorEvent::DELETED);
        deleted.push_back(e.anchor().anchor_id());
      }
      EXPECT_EQ(deleted, ids);
      EXPECT_STATUS(w.reader->Finish(), StatusCode::NOT_FOUND, "was deleted");
    }
  }
}

TEST_F(ServerTest, ServerShutdownEndsOpenStreams) {
  ASSERT_TRUE(h().create_standard_scene("s"));
  v1::Anchor a;
  ASSERT_TRUE(h().grasp_on_handle("s", &a).ok());
  Watch w = open_watch(h().stub(), "s");
  v1::AnchorEvent synced;
  read_snapshot(w, &synced);
  std::thread stopper([&] { h().server().Shutdown(); });
  const Status s = w.finish();
  stopper.join();
  EXPECT_NE(s.error_code(), StatusCode::DEADLINE_EXCEEDED) << "the stream must end before the client's deadline";
  EXPECT_EQ(s.error_code(), StatusCode::UNAVAILABLE) << describe(s);
  EXPECT_NE(s.error_message().find("shutting down"), std::string::npos) << describe(s);
}

}  // namespace
}  // namespace spacevla::anchor_server::testing
