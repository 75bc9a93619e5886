// The worker protocol (proto/worker_protocol.hpp): every event survives the line format, lines
// that are not events are told apart, and the exit codes are the documented numbers.
#include "proto/worker_protocol.hpp"

#include <gtest/gtest.h>

namespace wp = dem::proto::worker;
using nlohmann::json;

namespace {

wp::Event round_trip(const wp::Event& e) {
    const std::string line = wp::to_line(e);
    EXPECT_EQ(line.find('\n'), line.size() - 1) << line;
    const auto back = wp::parse_event(line);
    EXPECT_TRUE(back.has_value()) << line;
    return back.value_or(wp::Event{});
}

} // namespace

TEST(WorkerProtocol, EveryEventRoundTrips) {
    const auto start = std::get<wp::StartEvent>(round_trip(wp::StartEvent{2500, 222, 1e-3, 2, 9}));
    EXPECT_EQ(start.spheres, 2500);
    EXPECT_EQ(start.mobile, 222);
    EXPECT_EQ(start.dt, 1e-3);
    EXPECT_EQ(start.threads, 2);
    EXPECT_EQ(start.max_steps, 9);

    wp::ProgressEvent p;
    p.step = 1200;
    p.time = 1.2;
    p.kinetic_energy = 3.5e-7;
    p.mean_height = 20.25;
    p.mean_height_normalised = 1.0029;
    p.max_velocity = 0.01;
    p.max_force = 12.5;
    p.fraction = 0.25;
    p.steps_per_second = 800;
    p.eta_seconds = -1;
    const auto q = std::get<wp::ProgressEvent>(round_trip(p));
    EXPECT_EQ(q.step, p.step);
    EXPECT_EQ(q.time, p.time); // dump() writes the shortest text that reads back exactly
    EXPECT_EQ(q.kinetic_energy, p.kinetic_energy);
    EXPECT_EQ(q.mean_height_normalised, p.mean_height_normalised);
    EXPECT_EQ(q.eta_seconds, -1);
    EXPECT_EQ(wp::progress_json(q), wp::progress_json(p));

    EXPECT_EQ(std::get<wp::ResumedEvent>(round_trip(wp::ResumedEvent{77})).step, 77);
    EXPECT_EQ(std::get<wp::CheckpointEvent>(round_trip(wp::CheckpointEvent{78})).step, 78);
    const json summary = {{"stop_reason", "converged"}, {"steps", 60200}};
    EXPECT_EQ(std::get<wp::EndEvent>(round_trip(wp::EndEvent{summary})).summary, summary);

    const auto err = std::get<wp::ErrorEvent>(
        round_trip(wp::ErrorEvent{"bad_input", "packing: line 3: bad\nvalue", {{"line", 3}}}));
    EXPECT_EQ(err.code, "bad_input");
    EXPECT_EQ(err.message, "packing: line 3: bad\nvalue");
    EXPECT_EQ(err.details, (json{{"line", 3}}));
}

TEST(WorkerProtocol, TheWireNamesAreTheDocumentedOnes) {
    EXPECT_EQ(wp::to_json(wp::CheckpointEvent{5}), (json{{"event", "checkpoint"}, {"step", 5}}));
    EXPECT_EQ(wp::to_json(wp::ErrorEvent{"internal", "disk full", {}}),
              (json{{"event", "error"}, {"code", "internal"}, {"message", "disk full"}}));
    const json progress = wp::to_json(wp::ProgressEvent{});
    for (const char* key :
         {"event", "step", "time", "kinetic_energy", "mean_height", "mean_height_normalised",
          "max_velocity", "max_force", "fraction", "steps_per_second", "eta_seconds"})
        EXPECT_TRUE(progress.contains(key)) << key;
    EXPECT_EQ(progress.size(), 11u);
}

TEST(WorkerProtocol, LinesThatAreNotEventsAreIgnored) {
    for (const char* line :
         {"", "dem-worker: hello", "[1, 2]", "{\"step\": 1}", "{\"event\": 3}",
          "{\"event\": \"teleport\"}", "{\"event\": \"progress\", \"step\": \"many\"}",
          "{\"event\": \"progress\", \"step\": 1.5}", "{\"event\": \"error\", \"code\": 1}",
          "{\"event\": \"start\", \"spheres\": 1e999}", "{\"event\": \"checkpoint\""})
        EXPECT_FALSE(wp::parse_event(line).has_value()) << line;
}

TEST(WorkerProtocol, ExitCodes) {
    EXPECT_EQ(wp::code(wp::Exit::ok), 0);
    EXPECT_EQ(wp::code(wp::Exit::internal), 1);
    EXPECT_EQ(wp::code(wp::Exit::bad_input), 2);
    EXPECT_EQ(wp::code(wp::Exit::cap_reached), 3);
    EXPECT_EQ(wp::code(wp::Exit::cancelled), 4);
    EXPECT_EQ(wp::code(wp::Exit::blow_up), 5);
    EXPECT_EQ(wp::code(wp::Exit::suspended), 6);
    for (int c = 0; c <= 6; ++c)
        EXPECT_EQ(wp::code(*wp::exit_from_code(c)), c);
    EXPECT_FALSE(wp::exit_from_code(7).has_value());
    EXPECT_FALSE(wp::exit_from_code(-1).has_value());
    EXPECT_FALSE(wp::exit_from_code(139).has_value());
}

TEST(WorkerProtocol, ProgressNamesItsStage) {
    wp::ProgressEvent p;
    p.step = 10;
    p.stage = wp::StageProgress{1, "tilt", "tilt", "angle", 12.5};
    const json j = wp::to_json(p);
    EXPECT_EQ(j.at("stage"),
              (json{{"index", 1}, {"kind", "tilt"}, {"name", "tilt"}, {"angle", 12.5}}));
    const auto back = std::get<wp::ProgressEvent>(round_trip(p));
    ASSERT_TRUE(back.stage);
    EXPECT_EQ(*back.stage, *p.stage);
    p.stage = wp::StageProgress{0, "relax", "settle", "", 0};
    EXPECT_FALSE(wp::to_json(p).at("stage").contains("angle"));
    EXPECT_EQ(*std::get<wp::ProgressEvent>(round_trip(p)).stage, *p.stage);
    EXPECT_FALSE(wp::parse_event(R"({"event": "progress", "stage": 3})").has_value());
}
