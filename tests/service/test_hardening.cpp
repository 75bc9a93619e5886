// Hardening (label "service"): inputs that once stopped or wedged a real demd. Each test sends
// the reproducer, checks the named error, then that the daemon still serves.
#include "service_harness.hpp"

namespace demd_test {
namespace {

std::string submit_ok(RpcConn& c, const json& spec) {
    const json r = c.call("job.submit", {{"spec", spec}});
    EXPECT_TRUE(r.contains("result")) << r.dump();
    return r.value("result", json::object()).value("id", std::string());
}

void expect_serving(const Daemon& d) {
    RpcConn c(d.rpc_port);
    EXPECT_EQ(c.call("ping").at("result"), "pong");
    EXPECT_EQ(http_request(d.http_port, http::verb::get, "/v1/health").status, 200);
}

// A JSON number beyond the range of a double made nlohmann throw out_of_range, which escaped
// the reader and ended demd (before any token check).
TEST(Hardening, NumberBeyondADoubleIsAnErrorNotAnOutage) {
    Daemon d;
    d.start();
    {
        RpcConn c(d.rpc_port);
        const json r = c.raw(R"({"jsonrpc":"2.0","id":1e309,"method":"ping"})");
        EXPECT_EQ(r.at("error").at("code"), -32600) << r.dump();
        EXPECT_EQ(r.at("error").at("data").at("details").at("field"), "id");
        EXPECT_TRUE(r.at("id").is_null());
        const json s = c.raw(R"({"jsonrpc":"2.0","id":2,"method":"job.submit",)"
                             R"("params":{"spec":{"packing":{"positions":[[0,0,1e309]]}}}})");
        EXPECT_EQ(s.at("error").at("data").at("code"), "bad_spec") << s.dump();
        EXPECT_EQ(s.at("error").at("data").at("details").at("field"), "packing.positions[0][2]");
        // The same connection goes on.
        EXPECT_EQ(c.call("ping").at("result"), "pong");
    }
    const HttpResult r = http_request(d.http_port, http::verb::post, "/v1/jobs",
                                      R"({"spec":{"packing":{"positions":[[0,0,1e309]]}}})");
    EXPECT_EQ(r.status, 422) << r.body;
    EXPECT_EQ(r.json_body().at("error").at("code"), "bad_spec");
    EXPECT_EQ(r.json_body().at("error").at("details").at("field"), "packing.positions[0][2]");
    expect_serving(d);

    // dem-client refuses such a spec as bad input (exit 2), naming the field.
    const std::string dir = make_temp_dir("huge-number");
    write_file(dir + "/spec.json", R"({"packing": {"positions": [[0, 0, 1e309]]}})");
    const ClientResult c = run_client({"submit", dir + "/spec.json"}, {{"DEM_SERVER", d.server()}});
    EXPECT_EQ(c.code, 2) << c.out << c.err;
    EXPECT_NE(c.err.find("packing.positions[0][2]"), std::string::npos) << c.err;
    fs::remove_all(dir);
}

// Invalid UTF-8 in a path: quoting it in the error message threw type_error.316 (uncaught) for
// a file name, and answered 500 with the library's text for a job id.
TEST(Hardening, InvalidUtf8InThePathIsABadRequest) {
    Daemon d;
    d.start();
    for (const std::string target :
         {"/v1/jobs/x/files/%FF", "/v1/jobs/%FF", "/v1/jobs/%C0%AF/events",
          "/v1/jobs/abc/files/a%ED%A0%80", "/v1/jobs?state=%FF"}) {
        const HttpResult r = http_request(d.http_port, http::verb::get, target);
        EXPECT_EQ(r.status, 400) << target << ": " << r.body;
        EXPECT_EQ(r.json_body().at("error").at("code"), "invalid_request") << target;
        EXPECT_NE(r.json_body().at("error").at("message").get<std::string>().find("UTF-8"),
                  std::string::npos)
            << r.body;
    }
    // Well-formed UTF-8 that names no job is still a plain 404.
    const HttpResult r = http_request(d.http_port, http::verb::get, "/v1/jobs/%C3%A9t%C3%A9");
    EXPECT_EQ(r.status, 404) << r.body;
    expect_serving(d);
}

// A time step that cannot resolve the contact spun the worker at step 0 past every cap (dt
// 1e300), or let degenerate runs pass as converged at time 0 (gravity 1e300, dt 1e-320, k_n
// 1e300): each job now fails at once as bad input naming the field, and demd goes on.
TEST(Hardening, DegenerateTimeStepsFailTheJobWithANamedError) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    const std::vector<std::pair<json, std::string>> cases = {
        {{{"run", {{"dt", 1e300}}}}, "run.dt"},
        {{{"run", {{"dt", 1e-320}}}}, "run.dt"},
        {{{"model", {{"gravity", {0, 0, -1e300}}}}, {"run", {{"dt", nullptr}}}}, "model.kn"},
        {{{"model", {{"kn", 1e300}}}, {"run", {{"dt", nullptr}}}}, "model.kn"},
    };
    for (const auto& [change, field] : cases) {
        json spec = tiny_spec(3000, "degenerate");
        for (const auto& [section, values] : change.items())
            spec[section].update(values);
        const json r = c.call("job.submit", {{"spec", spec}});
        ASSERT_TRUE(r.contains("result")) << r.dump();
        const auto t0 = Clock::now();
        const json done = d.wait_final(r["result"]["id"].get<std::string>());
        EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 20);
        EXPECT_EQ(done.at("state"), "failed") << change.dump() << " " << done.dump();
        EXPECT_EQ(done.at("error").at("code"), "bad_input") << done.dump();
        EXPECT_NE(done.at("error").at("message").get<std::string>().find(field), std::string::npos)
            << done.dump();
    }
    expect_serving(d);
}

// True when the peer closed the socket within `seconds` (reads until EOF or an error).
bool closed_by_peer(tcp::socket& s, double seconds) {
    const auto end = Clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1000));
    s.non_blocking(true);
    std::array<char, 256> buf{};
    while (Clock::now() < end) {
        boost::system::error_code ec;
        s.read_some(asio::buffer(buf), ec);
        if (ec && ec != asio::error::would_block)
            return true;
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
}

// 64 connections that never complete a request (or send a blank line now and then) held every
// slot, /v1/health included. A connection's first request must now arrive within
// request_timeout; a connection that has made one keeps the idle timeout.
TEST(Hardening, ConnectionsWithoutARequestAreClosedAfterTheRequestTimeout) {
    Daemon d({"--request-timeout", "2", "--idle-timeout", "60", "--max-connections", "9"});
    d.start();
    asio::io_context io;
    auto connect = [&](std::uint16_t port) {
        auto s = std::make_unique<tcp::socket>(io);
        s->connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
        return s;
    };
    std::vector<std::unique_ptr<tcp::socket>> idle;
    for (int k = 0; k < 4; ++k)
        idle.push_back(connect(d.rpc_port));
    for (int k = 0; k < 3; ++k)
        idle.push_back(connect(d.http_port));
    auto blank = connect(d.rpc_port); // a blank line a second: not a request
    RpcConn served(d.rpc_port);       // made a request: stays
    EXPECT_EQ(served.call("ping").at("result"), "pong");
    // All nine slots are taken now; health answers again once the timeout has freed them.
    for (int t = 0; t < 4; ++t) {
        boost::system::error_code ignored; // it is closed part way: that is the point
        asio::write(*blank, asio::buffer(std::string("\n")), ignored);
        std::this_thread::sleep_for(std::chrono::milliseconds(1000));
    }
    for (auto& s : idle)
        EXPECT_TRUE(closed_by_peer(*s, 3)) << "an idle connection kept its slot";
    EXPECT_TRUE(closed_by_peer(*blank, 3)) << "blank lines kept the slot";
    EXPECT_EQ(served.call("ping").at("result"), "pong")
        << "a served session keeps the idle timeout";
    EXPECT_EQ(http_request(d.http_port, http::verb::get, "/v1/health").status, 200);
}

// A last JSON-RPC request without its newline, then a half-close (shutdown of the client's
// sending side): it is answered, not dropped.
TEST(Hardening, TheLastRpcLineBeforeAHalfCloseIsAnswered) {
    Daemon d;
    d.start();
    asio::io_context io;
    tcp::socket s(io);
    s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), d.rpc_port));
    asio::write(s, asio::buffer(std::string(R"({"jsonrpc":"2.0","id":1,"method":"ping"})"
                                            "\n"
                                            R"({"jsonrpc":"2.0","id":2,"method":"ping"})")));
    s.shutdown(tcp::socket::shutdown_send);
    std::string text;
    boost::system::error_code ec;
    std::array<char, 1024> buf{};
    while (!ec) {
        const std::size_t n = s.read_some(asio::buffer(buf), ec);
        text.append(buf.data(), n);
    }
    EXPECT_NE(text.find(R"("id":1)"), std::string::npos) << text;
    EXPECT_NE(text.find(R"("id":2)"), std::string::npos) << text;
}

// Sends a POST's headers (declaring a body of `length` bytes) and the first `sent` bytes of it;
// returns the socket, left open.
std::unique_ptr<tcp::socket> start_post(asio::io_context& io, std::uint16_t port,
                                        const std::string& target, std::size_t length,
                                        std::size_t sent, const std::string& extra = "") {
    auto s = std::make_unique<tcp::socket>(io);
    s->connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    const std::string head =
        "POST " + target + " HTTP/1.1\r\nHost: x\r\n" + extra +
        "Content-Type: application/json\r\nContent-Length: " + std::to_string(length) + "\r\n\r\n";
    asio::write(*s, asio::buffer(head + std::string(sent, ' ')));
    return s;
}

// The status line of the answer, waiting at most `seconds` ("" when none came).
std::string answer_status(tcp::socket& s, double seconds) {
    const auto end = Clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1000));
    s.non_blocking(true);
    std::string text;
    std::array<char, 4096> buf{};
    while (Clock::now() < end && text.find("\r\n") == std::string::npos) {
        boost::system::error_code ec;
        const std::size_t n = s.read_some(asio::buffer(buf), ec);
        text.append(buf.data(), n);
        if (ec && ec != asio::error::would_block)
            break;
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return text.substr(0, text.find("\r\n"));
}

// The token was checked only after the whole body had been read, and bodies were buffered
// without a global budget (30 connections holding big bodies took demd to 1.8 GB): the token
// is now checked after the headers, and bodies being received share max_buffered_bytes.
TEST(Hardening, TheTokenIsCheckedBeforeTheBodyAndBodiesShareABudget) {
    const std::string dir = make_temp_dir("budget");
    write_file(dir + "/token", "s3cret-token-0123456789\n");
    ::chmod((dir + "/token").c_str(), 0600);
    Daemon d({"--token-file", dir + "/token", "--max-request-bytes", "800k", "--max-buffered-bytes",
              "1M", "--request-timeout", "5"});
    d.start();
    asio::io_context io;
    // No token: 401 at once, while most of the body is still unsent; a body announced over
    // max_request_bytes: 413 at once.
    auto anonymous = start_post(io, d.http_port, "/v1/jobs", 700'000, 10);
    const std::string status = answer_status(*anonymous, 2);
    EXPECT_NE(status.find(" 401 "), std::string::npos) << status;
    auto huge = start_post(io, d.http_port, "/v1/jobs", 50u << 20, 10);
    const std::string too_big = answer_status(*huge, 2);
    EXPECT_NE(too_big.find(" 413 "), std::string::npos) << too_big;
    const std::string auth = "Authorization: Bearer s3cret-token-0123456789\r\n";
    // One body of 700 kB being received takes most of the 1 MB budget: a second is refused at
    // its headers with its own limit, and admitted once the first is done.
    auto first = start_post(io, d.http_port, "/v1/jobs", 700'000, 10, auth);
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    auto second = start_post(io, d.http_port, "/v1/jobs", 700'000, 10, auth);
    const std::string refused = answer_status(*second, 2);
    EXPECT_NE(refused.find(" 503 "), std::string::npos) << refused;
    boost::system::error_code ignored;
    first->close(ignored);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const HttpResult r = http_request(d.http_port, http::verb::post, "/v1/jobs",
                                      json{{"spec", tiny_spec(100, "after")}}.dump(),
                                      {{"Authorization", "Bearer s3cret-token-0123456789"}});
    EXPECT_EQ(r.status, 201) << r.body;
    const HttpResult over =
        http_request(d.http_port, http::verb::post, "/v1/jobs", std::string(700'000, ' ') + "{}",
                     {{"Authorization", "Bearer s3cret-token-0123456789"}});
    EXPECT_EQ(over.status, 400) << "a whole body within the budget is read and parsed";
    EXPECT_EQ(http_request(d.http_port, http::verb::get, "/v1/health").status, 200);
}

// A demd.db truncated to 0 bytes beside job folders started an empty store and hid every job:
// demd now refuses to start, saying what it found, and leaves the folder as it was.
TEST(Hardening, AnEmptyDatabaseBesideJobFoldersIsRefused) {
    Daemon d;
    d.start();
    std::string id;
    {
        RpcConn c(d.rpc_port);
        id = submit_ok(c, tiny_spec(200, "kept"));
        ASSERT_EQ(d.wait_final(id).at("state"), "succeeded");
    }
    EXPECT_EQ(d.terminate(), 0);
    const std::string db = d.data() + "/demd.db";
    fs::resize_file(db, 0);
    fs::remove(db + "-wal");
    fs::remove(db + "-shm");
    try {
        d.start();
        ADD_FAILURE() << "demd started on an empty database beside job folders";
    } catch (const std::runtime_error&) {
        const std::string log = d.log();
        EXPECT_NE(log.find("is empty (0 bytes)"), std::string::npos) << log;
        EXPECT_NE(log.find("1 job folder"), std::string::npos) << log;
    }
    EXPECT_EQ(fs::file_size(db), 0u);
    EXPECT_TRUE(fs::exists(d.job_dir(id) + "/result.h5"));
}

// A DEM_ISA the CPU lacks made every job fail as bad input, one by one: demd asks its worker
// for the vector path at the start (dem-worker --vector-path), refuses to start with exit 2
// naming DEM_ISA, and leaves no data folder; started normally it logs the path.
TEST(Hardening, ADemIsaTheWorkersCannotTakeIsAConfigurationError) {
    const std::string dir = testing::TempDir() + "/demd-isa-" + std::to_string(::getpid());
    fs::remove_all(dir);
    const pid_t pid = spawn({DEMD_BIN, "--data-dir", dir + "/data", "--rpc-listen", "127.0.0.1:0",
                             "--http-listen", "127.0.0.1:0", "--worker-binary", DEM_WORKER_BIN},
                            dir + ".out", dir + ".err", {{"DEM_ISA", "avx9"}});
    EXPECT_EQ(wait_exit(pid, 30), 2);
    const std::string err = read_file(dir + ".err");
    EXPECT_NE(err.find("--vector-path"), std::string::npos) << err;
    EXPECT_NE(err.find("DEM_ISA=avx9"), std::string::npos) << err;
    EXPECT_FALSE(fs::exists(dir + "/data"));
    fs::remove(dir + ".out");
    fs::remove(dir + ".err");

    Daemon d;
    d.start();
    const std::string log = d.log();
    EXPECT_TRUE(log.find("vector path portable") != std::string::npos ||
                log.find("vector path avx2") != std::string::npos ||
                log.find("vector path avx512") != std::string::npos)
        << log;
    expect_serving(d);
}

// A SIGSTOPped worker's job stayed running for ever: the watchdog kills a worker that writes
// nothing for worker_stall_seconds, and the job fails as worker_stalled.
TEST(Hardening, AStoppedWorkerIsKilledAndItsJobFailsAsStalled) {
    Daemon d({"--worker-stall-seconds", "2"});
    d.start();
    RpcConn c(d.rpc_port);
    const std::string id = submit_ok(c, tiny_spec(100'000'000, "stopped"));
    ASSERT_TRUE(wait_for([&] { return !worker_pids(d.job_dir(id)).empty(); }, 20));
    for (const pid_t pid : worker_pids(d.job_dir(id)))
        ::kill(pid, SIGSTOP);
    const auto t0 = Clock::now();
    const json done = d.wait_final(id, 30);
    EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 10);
    EXPECT_EQ(done.at("state"), "failed") << done.dump();
    EXPECT_EQ(done.at("error").at("code"), "worker_stalled") << done.dump();
    EXPECT_NE(done.at("error").at("message").get<std::string>().find("worker_stall_seconds"),
              std::string::npos);
    EXPECT_TRUE(wait_for([&] { return worker_pids(d.job_dir(id)).empty(); }, 10));
    expect_serving(d);
}

// A tmpfs of `megabytes` mounted on folder/data for the life of the object (CI runs as root and
// can mount; elsewhere the test says it cannot and skips).
class SmallDisk {
public:
    SmallDisk(const std::string& folder, int megabytes) : at_(folder + "/data") {
        fs::create_directories(at_);
        const std::string cmd = "mount -t tmpfs -o size=" + std::to_string(megabytes) + "m tmpfs " +
                                at_ + " 2>/dev/null";
        mounted_ = std::system(cmd.c_str()) == 0;
    }
    ~SmallDisk() {
        if (mounted_)
            std::system(("umount -l " + at_ + " 2>/dev/null").c_str());
    }
    bool mounted() const { return mounted_; }
    // Writes a file until the disk is full.
    void fill() const {
        std::system(("dd if=/dev/zero of=" + at_ + "/filler bs=64k 2>/dev/null").c_str());
    }
    void free() const { fs::remove(at_ + "/filler"); }

private:
    std::string at_;
    bool mounted_ = false;
};

// The disk fills while a job runs and another waits: the first one's end cannot be recorded
// ("database or disk is full"). demd must not keep the job as running with no worker (a stop
// then waited on it forever), must start the waiting job once space is back without a new
// submit waking it, and must stop at once on SIGTERM.
TEST(Hardening, AFullDiskNeitherWedgesTheStopNorStallsTheQueue) {
    const std::string folder = make_temp_dir("full-disk");
    SmallDisk disk(folder, 24);
    if (!disk.mounted())
        GTEST_SKIP() << "cannot mount a tmpfs here (not root?): the full-disk test needs one";
    {
        Daemon d({"--workers", "1"}, folder);
        d.start();
        RpcConn c(d.rpc_port);
        const std::string first = submit_ok(c, tiny_spec(60000, "first"));
        const std::string second = submit_ok(c, tiny_spec(2000, "second"));
        ASSERT_TRUE(wait_for([&] { return d.status(first).at("state") == "running"; }, 20));
        disk.fill();
        // The first job ends (its worker cannot write its results); its end is recorded once
        // space is back.
        ASSERT_TRUE(wait_for([&] { return worker_pids(d.job_dir(first)).empty(); }, 60));
        std::this_thread::sleep_for(std::chrono::milliseconds(1500));
        disk.free();
        const json a = d.wait_final(first, 30);
        EXPECT_TRUE(a.at("state") == "failed" || a.at("state") == "succeeded") << a.dump();
        const json b = d.wait_final(second, 30);
        EXPECT_EQ(b.at("state"), "succeeded") << b.dump() << "\n" << d.log();
        expect_serving(d);
        EXPECT_EQ(d.terminate(15), 0) << d.log();
    }
    {
        // Full again, with a job running: SIGTERM ends demd promptly.
        Daemon d({"--workers", "1"}, folder);
        d.start();
        RpcConn c(d.rpc_port);
        const std::string id = submit_ok(c, tiny_spec(400000, "long"));
        ASSERT_TRUE(wait_for([&] { return d.status(id).at("state") == "running"; }, 20));
        disk.fill();
        std::this_thread::sleep_for(std::chrono::milliseconds(500));
        const auto t0 = Clock::now();
        EXPECT_EQ(d.terminate(30), 0) << d.log();
        EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 25);
        disk.free();
    }
}

// Uploads and submits on a full disk answered 500 internal: now 507 no_space, nothing stored,
// and they work again once there is room.
TEST(Hardening, AFullDiskIsNoSpaceForUploadsAndSubmits) {
    const std::string folder = make_temp_dir("no-space");
    SmallDisk disk(folder, 8);
    if (!disk.mounted())
        GTEST_SKIP() << "cannot mount a tmpfs here (not root?): the full-disk test needs one";
    Daemon d({}, folder);
    d.start();
    disk.fill();
    HttpResult r = http_request(d.http_port, http::verb::post, "/v1/inputs",
                                std::string(200000, ' ') + "0 0 0.5\n1.5 0 0.5\n");
    EXPECT_EQ(r.status, 507) << r.body;
    EXPECT_EQ(r.json_body().at("error").at("code"), "no_space") << r.body;
    r = http_request(d.http_port, http::verb::post, "/v1/jobs",
                     json{{"spec", tiny_spec(100, "full")}}.dump());
    EXPECT_EQ(r.status, 507) << r.body;
    EXPECT_EQ(r.json_body().at("error").at("code"), "no_space") << r.body;
    RpcConn c(d.rpc_port);
    const json rpc = c.call("job.submit", {{"spec", tiny_spec(100, "full")}});
    EXPECT_EQ(rpc.at("error").at("code"), -32009) << rpc.dump();
    EXPECT_EQ(c.call("job.list").at("result").at("jobs").size(), 0u) << "nothing was stored";
    disk.free();
    r = http_request(d.http_port, http::verb::post, "/v1/jobs",
                     json{{"spec", tiny_spec(100, "room")}}.dump());
    EXPECT_EQ(r.status, 201) << r.body;
    expect_serving(d);
}

// A job file replaced by a symbolic link is not served (it could point anywhere).
TEST(Hardening, JobFilesThatAreSymlinksAreNotServed) {
    Daemon d;
    d.start();
    RpcConn c(d.rpc_port);
    const std::string id = submit_ok(c, tiny_spec(200, "link"));
    ASSERT_EQ(d.wait_final(id).at("state"), "succeeded");
    const std::string log = d.job_dir(id) + "/log.txt";
    fs::remove(log);
    fs::create_symlink("/etc/passwd", log);
    const HttpResult r =
        http_request(d.http_port, http::verb::get, "/v1/jobs/" + id + "/files/log.txt");
    EXPECT_EQ(r.status, 404) << r.body;
    EXPECT_EQ(r.body.find("root:"), std::string::npos);
    const json f = c.call("job.fetch", {{"id", id}, {"file", "log.txt"}});
    EXPECT_TRUE(f.contains("error")) << f.dump();
}

} // namespace
} // namespace demd_test
