// Checkpoints: a run saved and restored mid-way continues bit for bit as the uninterrupted run,
// in the engine, and through dem-worker killed with SIGKILL and restarted with --resume.
#include "proto/job_spec.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/job_setup.hpp"
#include "shipped_examples.hpp"
#include "worker_process.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <sys/wait.h>
#include <unistd.h>

using namespace dem;
namespace fs = std::filesystem;

namespace {

using test::example_dir;
using test::example_spec;
using test::run_worker;

std::vector<double> positions_by_id(const engine::Simulation& sim) {
    const auto& p = sim.particles();
    std::vector<double> x(3 * p.n_owned);
    for (std::size_t i = 0; i < p.n_owned; ++i)
        for (int k = 0; k < 3; ++k)
            x[3 * static_cast<std::size_t>(p.id[i]) + k] = p.position[i][k];
    return x;
}

std::string write_spec(const std::string& dir, const proto::JobSpec& spec) {
    fs::create_directories(dir);
    const std::string path = dir + "/spec.json";
    std::ofstream(path) << proto::to_json(spec).dump(2);
    return path;
}

} // namespace

TEST(Checkpoint, EngineStateRestoresBitForBit) {
    proto::JobSpec spec = example_spec();
    server::PreparedJob job = server::prepare_job(spec, example_dir, {}, 0);
    engine::Simulation a(job.particles, job.config);
    for (int s = 0; s < 1500; ++s)
        a.step();
    std::stringstream saved;
    a.save_state(saved);
    for (int s = 0; s < 1500; ++s)
        a.step();

    // A new simulation from the same setup, then the saved state.
    engine::Simulation b(job.particles, job.config);
    b.restore_state(saved);
    EXPECT_EQ(b.step_count(), 1500);
    for (int s = 0; s < 1500; ++s)
        b.step();
    EXPECT_EQ(positions_by_id(a), positions_by_id(b));
    EXPECT_GT(a.neighbours().builds, 10) << "the test must cross rebuilds";
}

TEST(Checkpoint, RunStepsHasTheBitsOfSingleSteps) {
    // run_steps makes a step's last half kick and the next one's first in one pass: the state
    // must be that of the same number of single steps, velocities and spins included.
    proto::JobSpec spec = example_spec();
    server::PreparedJob job = server::prepare_job(spec, example_dir, {}, 0);
    engine::Simulation a(job.particles, job.config), b(job.particles, job.config);
    for (int s = 0; s < 700; ++s)
        a.step();
    b.run_steps(1);
    b.run_steps(0);
    b.run_steps(699);
    EXPECT_EQ(b.step_count(), 700);
    EXPECT_EQ(a.time(), b.time());
    const auto& pa = a.particles();
    const auto& pb = b.particles();
    for (std::size_t i = 0; i < pa.n_owned; ++i) {
        ASSERT_EQ(pa.id[i], pb.id[i]);
        for (int k = 0; k < 3; ++k) {
            EXPECT_EQ(pa.position[i][k], pb.position[i][k]) << i;
            EXPECT_EQ(pa.velocity[i][k], pb.velocity[i][k]) << i;
            EXPECT_EQ(pa.angular_velocity[i][k], pb.angular_velocity[i][k]) << i;
            EXPECT_EQ(pa.force[i][k], pb.force[i][k]) << i;
        }
    }
    EXPECT_GT(a.neighbours().builds, 5) << "the test must cross rebuilds";
}

TEST(Checkpoint, RunStepsStopsAtABlowUp) {
    // A time step far too large for the stiffness: the overlap runs away in the first steps, and
    // run_steps returns after the step that found it rather than stepping on.
    proto::JobSpec spec = example_spec();
    server::PreparedJob job = server::prepare_job(spec, example_dir, {}, 0);
    job.config.dt *= 200;
    engine::Simulation a(job.particles, job.config);
    a.run_steps(100000);
    ASSERT_FALSE(a.blow_up().empty());
    EXPECT_LT(a.step_count(), 100000);
    engine::Simulation b(job.particles, job.config);
    while (b.blow_up().empty())
        b.step();
    EXPECT_EQ(a.step_count(), b.step_count());
}

TEST(Checkpoint, CorruptStateIsRejected) {
    proto::JobSpec spec = example_spec();
    server::PreparedJob job = server::prepare_job(spec, example_dir, {}, 1);
    engine::Simulation a(job.particles, job.config);
    std::stringstream saved;
    a.save_state(saved);
    std::string bytes = saved.str();
    std::stringstream truncated(bytes.substr(0, bytes.size() / 2));
    EXPECT_THROW(a.restore_state(truncated), std::runtime_error);
    std::stringstream garbage(std::string(1000, 'x'));
    EXPECT_THROW(a.restore_state(garbage), std::runtime_error);
}

TEST(Checkpoint, WorkerKilledAndResumedGivesTheSameResult) {
    const std::string root =
        (fs::temp_directory_path() / ("dem-ckpt-" + std::to_string(getpid()))).string();
    fs::remove_all(root);
    proto::JobSpec spec = example_spec();
    spec.packing.path = example_dir + "/cylinder-2k.txt";
    spec.run.stop.reset();
    spec.run.max_steps = 40000; // about a second: still running 0.2 s after the first checkpoint
    spec.run.checkpoint_every_seconds = 0.05;
    spec.run.threads = 1;
    const std::string spec_path = write_spec(root, spec);

    ASSERT_EQ(run_worker({"--spec", spec_path, "--out", root + "/straight"}), 0);

    // Start, wait for a checkpoint, kill -9, resume.
    pid_t pid = 0;
    run_worker({"--spec", spec_path, "--out", root + "/killed"}, &pid, false);
    const std::string ckpt = root + "/killed/checkpoint.bin";
    for (int i = 0; i < 600 && !fs::exists(ckpt); ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(fs::exists(ckpt)) << "no checkpoint was written";
    ASSERT_TRUE(WIFSIGNALED(status)) << "the worker finished before it could be killed";
    EXPECT_FALSE(fs::exists(root + "/killed/result.h5"));
    ASSERT_EQ(run_worker({"--spec", spec_path, "--out", root + "/killed", "--resume"}), 0);

    auto a = server::H5File::open_read(root + "/straight/result.h5");
    auto b = server::H5File::open_read(root + "/killed/result.h5");
    EXPECT_EQ(a.read_doubles("/particles/final/position"),
              b.read_doubles("/particles/final/position"));
    EXPECT_EQ(a.read_doubles("/particles/final/velocity"),
              b.read_doubles("/particles/final/velocity"));
    EXPECT_EQ(a.read_doubles("/series/kinetic_energy"), b.read_doubles("/series/kinetic_energy"));
    EXPECT_FALSE(fs::exists(ckpt)) << "the checkpoint is removed once the results exist";
    fs::remove_all(root);
}

TEST(Checkpoint, SuspendWritesACheckpointAndExits6) {
    const std::string root =
        (fs::temp_directory_path() / ("dem-susp-" + std::to_string(getpid()))).string();
    fs::remove_all(root);
    proto::JobSpec spec = example_spec();
    spec.packing.path = example_dir + "/cylinder-2k.txt";
    spec.run.stop.reset();
    spec.run.max_steps = 200000;
    spec.run.threads = 1;
    const std::string spec_path = write_spec(root, spec);
    pid_t pid = 0;
    run_worker({"--spec", spec_path, "--out", root + "/out"}, &pid, false);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    kill(pid, SIGUSR1);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status));
    EXPECT_EQ(WEXITSTATUS(status), 6);
    EXPECT_TRUE(fs::exists(root + "/out/checkpoint.bin"));
    EXPECT_FALSE(fs::exists(root + "/out/result.h5"));
    fs::remove_all(root);
}

// A protocol (relax, then `stage`) killed with SIGKILL in the middle of the stage and resumed
// ends with the same bits as the uninterrupted run, its stage records included.
void expect_killed_mid_stage_resumes(const std::string& name, proto::StageSpec stage,
                                     const std::vector<std::string>& stage_datasets) {
    const std::string root =
        (fs::temp_directory_path() / ("dem-ckpt-" + name + "-" + std::to_string(getpid())))
            .string();
    fs::remove_all(root);
    proto::JobSpec spec = example_spec();
    spec.packing.path = example_dir + "/cylinder-2k.txt";
    spec.run.stop = proto::StopSpec{1e-6, std::nullopt, std::nullopt, 100, 3};
    spec.run.checkpoint_every_seconds = 0.05;
    spec.run.threads = 1;
    proto::StageSpec relax;
    relax.name = "settle";
    stage.name = name;
    const std::string kind(proto::stage_kind(stage));
    spec.protocol = {relax, stage};
    const std::string spec_path = write_spec(root, spec);

    ASSERT_EQ(run_worker({"--spec", spec_path, "--out", root + "/straight"}), 0);

    pid_t pid = 0;
    run_worker({"--spec", spec_path, "--out", root + "/killed"}, &pid, false);
    const auto in_stage = [&] {
        std::ifstream log(root + "/killed/log.txt");
        std::stringstream s;
        s << log.rdbuf();
        return s.str().find("stage 1 (" + kind) != std::string::npos;
    };
    for (int i = 0; i < 3000 && !in_stage(); ++i)
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
    kill(pid, SIGKILL);
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(in_stage()) << "the " << kind << " never began";
    ASSERT_TRUE(WIFSIGNALED(status)) << "the worker finished before it could be killed";
    ASSERT_TRUE(fs::exists(root + "/killed/checkpoint.bin"));
    ASSERT_EQ(run_worker({"--spec", spec_path, "--out", root + "/killed", "--resume"}), 0);

    auto a = server::H5File::open_read(root + "/straight/result.h5");
    auto b = server::H5File::open_read(root + "/killed/result.h5");
    std::vector<std::string> paths = {
        "/particles/final/position", "/particles/final/velocity",
        "/particles/final/force",    "/series/step",
        "/series/kinetic_energy",    "/series/mean_height",
        "/stages/0/series/step",     "/stages/0/final/position",
        "/stages/1/series/step",     "/stages/1/series/kinetic_energy",
        "/stages/1/final/position",  "/analysis/stress/sigma"};
    for (const std::string& d : stage_datasets)
        paths.push_back("/stages/1/series/" + d);
    for (const std::string& path : paths)
        EXPECT_EQ(a.read_doubles(path), b.read_doubles(path)) << path;
    std::ifstream fa(root + "/straight/summary.json"), fb(root + "/killed/summary.json");
    const nlohmann::json sa = nlohmann::json::parse(fa), sb = nlohmann::json::parse(fb);
    EXPECT_EQ(sa.at("stages"), sb.at("stages"));
    EXPECT_EQ(sa.at("stages").size(), 2u);
    EXPECT_EQ(sa.at("stages")[1].at("kind"), kind);
    fs::remove_all(root);
}

TEST(Checkpoint, WorkerKilledMidTiltResumesToTheSameBits) {
    proto::StageSpec tilt;
    proto::TiltStage t;
    t.rate = 3;
    t.max_angle = 40;
    t.after_avalanche = 2;
    tilt.kind = t;
    expect_killed_mid_stage_resumes("tilt", tilt, {"angle", "sliding_fraction"});
}

TEST(Checkpoint, WorkerKilledMidCompressionResumesToTheSameBits) {
    proto::StageSpec compress;
    proto::CompressStage c;
    c.strain_rate = 5e-4;
    c.target_stress = 30;
    c.unload = true;
    compress.kind = c;
    expect_killed_mid_stage_resumes(
        "compress", compress,
        {"strain", "stress", "stress_tensor", "packing_fraction", "contact_number"});
}

TEST(Checkpoint, WorkerKilledMidTapsResumesToTheSameBits) {
    proto::StageSpec tap;
    proto::TapStage t;
    t.taps = 2;
    t.gamma = 2;
    t.frequency = 0.5;
    tap.kind = t;
    expect_killed_mid_stage_resumes(
        "tap", tap,
        {"tap", "vessel_displacement", "packing_fraction", "contact_number", "tap_step"});
}
