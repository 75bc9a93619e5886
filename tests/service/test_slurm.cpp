// The Slurm executor end to end (docs/cluster.md), on the single-host Slurm of
// deploy/slurm-dev.sh (ctest label slurm; the fixture SlurmDev starts and stops it): jobs and
// a sweep go through sbatch and give the bits of a local run; a cancel reaches Slurm; demd
// killed with -9 re-attaches to its batch job; a requeued batch job and one that hits its time
// limit resume from their checkpoint, to the same bits. Skipped where no Slurm answers.
#include "server/h5/h5_file.hpp"
#include "service_harness.hpp"

using namespace demd_test;

namespace {

bool slurm_answers() {
    return std::system("sinfo -h >/dev/null 2>&1") == 0;
}

#define REQUIRE_SLURM()                                                                            \
    do {                                                                                           \
        if (!slurm_answers())                                                                      \
            GTEST_SKIP() << "no Slurm answers (sinfo): start one with deploy/slurm-dev.sh";        \
    } while (0)

// The first line of a command's output.
std::string shell(const std::string& cmd) {
    std::string out;
    if (FILE* p = ::popen(cmd.c_str(), "r")) {
        char buf[512];
        while (std::fgets(buf, sizeof buf, p))
            out += buf;
        ::pclose(p);
    }
    return out.substr(0, out.find('\n'));
}

std::string sacct_state(const std::string& slurm_id) {
    return shell("sacct -n -P -X -o State,ExitCode -j " + slurm_id);
}

// The result of the same spec run by dem-worker here, without demd or Slurm.
std::string local_result(const std::string& job_dir, const std::string& tag) {
    const std::string out = make_temp_dir("local-" + tag);
    const int code = std::system((std::string(DEM_WORKER_BIN) + " --spec " + job_dir +
                                  "/spec.json --out " + out + " --threads 1 --quiet >/dev/null")
                                     .c_str());
    EXPECT_EQ(code, 0); // run.stop null: exactly max_steps, exit 0
    return out + "/result.h5";
}

// The datasets that must agree to the bit between two runs of one spec.
void expect_same_bits(const std::string& a, const std::string& b) {
    dem::server::H5File fa = dem::server::H5File::open_read(a);
    dem::server::H5File fb = dem::server::H5File::open_read(b);
    for (const char* path :
         {"/particles/final/position", "/particles/final/velocity",
          "/particles/final/angular_velocity", "/particles/final/force", "/series/kinetic_energy",
          "/series/mean_height", "/analysis/rdf/final", "/analysis/stress/sigma"})
        EXPECT_EQ(fa.read_doubles(path), fb.read_doubles(path)) << path;
    EXPECT_EQ(fa.read_int64("/series/step"), fb.read_int64("/series/step"));
}

json slurm_spec(std::int64_t steps, const std::string& name) {
    json spec = tiny_spec(steps, name);
    spec["run"]["checkpoint_every_seconds"] = 0.5;
    return spec;
}

std::vector<std::string> slurm_flags(std::vector<std::string> more = {}) {
    std::vector<std::string> f = {"--executor", "slurm",     "--slurm.poll_seconds",
                                  "0.5",        "--workers", "2"};
    f.insert(f.end(), more.begin(), more.end());
    return f;
}

// The job's Slurm id once sbatch has answered.
std::string wait_slurm_id(Daemon& d, const std::string& id) {
    json job;
    wait_for(
        [&] {
            job = d.status(id);
            return job.at("slurm_job_id").is_string() && job.at("state") == "running";
        },
        60);
    EXPECT_TRUE(job.at("slurm_job_id").is_string()) << job.dump();
    return job.at("slurm_job_id").is_string() ? job.at("slurm_job_id").get<std::string>() : "";
}

// The batch job's worker has begun stepping (its events file has a progress line).
bool wait_progress(Daemon& d, const std::string& id) {
    return wait_for(
        [&] {
            return read_file(d.job_dir(id) + "/events.jsonl").find("\"progress\"") !=
                   std::string::npos;
        },
        120);
}

// A job of `steps` steps submitted as a batch job whose worker has begun stepping: its id and
// its Slurm id.
struct BatchJob {
    std::string id, slurm_id;
};
BatchJob submit_running(Daemon& d, std::int64_t steps, const std::string& name) {
    RpcConn c(d.rpc_port);
    BatchJob b;
    b.id = c.call("job.submit", {{"spec", slurm_spec(steps, name)}}).at("result").at("id");
    b.slurm_id = wait_slurm_id(d, b.id);
    EXPECT_TRUE(wait_progress(d, b.id)) << "the batch job's worker did not start";
    return b;
}

} // namespace

TEST(SlurmExecutor, JobsAndASweepRunAsBatchJobsWithTheLocalBits) {
    REQUIRE_SLURM();
    Daemon d(slurm_flags());
    d.start();
    RpcConn c(d.rpc_port);
    const std::string id =
        c.call("job.submit", {{"spec", slurm_spec(20000, "slurm-job")}}).at("result").at("id");
    const json done = d.wait_final(id, 180);
    ASSERT_EQ(done.at("state"), "succeeded") << done.dump() << d.log();
    EXPECT_EQ(done.at("executor"), "slurm");
    ASSERT_TRUE(done.at("slurm_job_id").is_string());
    EXPECT_EQ(sacct_state(done.at("slurm_job_id")), "COMPLETED|0:0");
    EXPECT_EQ(done.at("attempts"), 1);
    EXPECT_TRUE(done.at("slurm_state").is_null()); // followed no more
    EXPECT_EQ(done.at("progress").at("step"), 20000);
    expect_same_bits(d.job_dir(id) + "/result.h5", local_result(d.job_dir(id), "job"));
    // The live series came from the worker's files on the shared folder.
    const HttpResult s =
        http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/series?fields=time");
    EXPECT_EQ(s.json_body().at("step").size(), 201u);

    const json sweep = c.call("sweep.submit", {{"spec", slurm_spec(5000, "slurm-sweep")},
                                               {"parameters", {{"model.mu", {0.3, 0.6}}}}})
                           .at("result");
    ASSERT_EQ(sweep.at("jobs").size(), 2u) << sweep.dump();
    for (const json& j : sweep.at("jobs")) {
        const json end = d.wait_final(j.at("id"), 180);
        EXPECT_EQ(end.at("state"), "succeeded") << end.dump();
        EXPECT_EQ(end.at("executor"), "slurm");
    }
    const ClientResult status = run_client({"--server", d.server(), "status", id});
    EXPECT_NE(status.out.find("executor      slurm (Slurm job " +
                              done.at("slurm_job_id").get<std::string>() + ")"),
              std::string::npos)
        << status.out;
}

TEST(SlurmExecutor, ACancelReachesSlurm) {
    REQUIRE_SLURM();
    Daemon d(slurm_flags());
    d.start();
    const auto [id, sid] = submit_running(d, 900'000'000, "cancel");
    ASSERT_FALSE(HasFailure());
    RpcConn c(d.rpc_port);
    // The job object follows the batch job's state in Slurm.
    EXPECT_TRUE(wait_for([&] { return d.status(id).at("slurm_state") == "RUNNING"; }, 30))
        << d.status(id).dump();
    const ClientResult status = run_client({"--server", d.server(), "status", id});
    EXPECT_NE(status.out.find("(Slurm job " + sid + ", RUNNING)"), std::string::npos) << status.out;
    const json r = c.call("job.cancel", {{"id", id}});
    EXPECT_EQ(r.at("result").at("state"), "cancelled") << r.dump();
    // The batch job ended: its worker was interrupted (results written, exit 4).
    EXPECT_TRUE(wait_for([&] { return shell("squeue -h -j " + sid + " -o %T").empty(); }, 60));
    EXPECT_EQ(sacct_state(sid), "FAILED|4:0");
    EXPECT_TRUE(fs::exists(d.job_dir(id) + "/result.h5"));
}

TEST(SlurmExecutor, AKilledDemdReattachesToItsBatchJob) {
    REQUIRE_SLURM();
    Daemon d(slurm_flags());
    d.start();
    const auto [id, sid] = submit_running(d, 4'000'000, "reattach");
    ASSERT_FALSE(HasFailure());
    d.kill9();
    EXPECT_EQ(shell("squeue -h -j " + sid + " -o %T"), "RUNNING"); // it runs on without demd
    d.start();
    const json done = d.wait_final(id, 300);
    ASSERT_EQ(done.at("state"), "succeeded") << done.dump() << d.log();
    EXPECT_EQ(done.at("slurm_job_id"), sid); // the same batch job: none ran twice
    EXPECT_EQ(done.at("attempts"), 1);
    EXPECT_NE(d.log().find("re-attached to Slurm job " + sid), std::string::npos);
    expect_same_bits(d.job_dir(id) + "/result.h5", local_result(d.job_dir(id), "reattach"));
}

TEST(SlurmExecutor, ARequeuedBatchJobResumesFromItsCheckpoint) {
    REQUIRE_SLURM();
    Daemon d(slurm_flags());
    d.start();
    const auto [id, sid] = submit_running(d, 4'000'000, "requeue");
    ASSERT_FALSE(HasFailure());
    std::this_thread::sleep_for(std::chrono::seconds(2)); // a checkpoint or more
    ASSERT_EQ(std::system(("scontrol requeue " + sid).c_str()), 0);
    const json done = d.wait_final(id, 400);
    ASSERT_EQ(done.at("state"), "succeeded") << done.dump() << d.log();
    EXPECT_EQ(done.at("slurm_job_id"), sid);
    const std::string log = read_file(d.job_dir(id) + "/log.txt");
    EXPECT_NE(log.find("suspended at step"), std::string::npos) << log;
    EXPECT_NE(log.find("resumed from checkpoint at step"), std::string::npos) << log;
    expect_same_bits(d.job_dir(id) + "/result.h5", local_result(d.job_dir(id), "requeue"));
}

TEST(SlurmExecutor, ATimeLimitCheckpointsAndTheJobResumes) {
    REQUIRE_SLURM();
    // One minute of Slurm time, the warning 30 s before it: a job of more than 30 s of steps
    // is suspended at least once and handed to Slurm again by demd.
    Daemon d(slurm_flags({"--slurm.extra_args", "--time=1", "--slurm.signal_seconds", "30"}));
    d.start();
    RpcConn c(d.rpc_port);
    const std::string id = c.call("job.submit", {{"spec", slurm_spec(30'000'000, "time-limit")}})
                               .at("result")
                               .at("id");
    const json done = d.wait_final(id, 540);
    ASSERT_EQ(done.at("state"), "succeeded") << done.dump() << d.log();
    EXPECT_GE(done.at("attempts").get<int>(), 2) << d.log();
    const std::string log = read_file(d.job_dir(id) + "/log.txt");
    EXPECT_NE(log.find("resumed from checkpoint at step"), std::string::npos) << log;
    expect_same_bits(d.job_dir(id) + "/result.h5", local_result(d.job_dir(id), "time"));
}
