// Test harness for the service tests: a real demd on 127.0.0.1 with port 0 and its own data
// folder, a line-oriented JSON-RPC connection, a small HTTP client, the real dem-client, and tiny
// job specs that finish in well under a second.
#pragma once

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/read_until.hpp>
#include <boost/asio/streambuf.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <openssl/evp.h>

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace demd_test {

namespace fs = std::filesystem;
namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using nlohmann::json;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;

// SHA-256 in hex, by OpenSSL directly (not by the project's codec that the daemon uses).
inline std::string sha256_hex(const std::string& data) {
    unsigned char d[EVP_MAX_MD_SIZE];
    unsigned int n = 0;
    EVP_Digest(data.data(), data.size(), d, &n, EVP_sha256(), nullptr);
    static const char* digits = "0123456789abcdef";
    std::string out;
    for (unsigned int i = 0; i < n; ++i) {
        out += digits[d[i] >> 4];
        out += digits[d[i] & 15];
    }
    return out;
}

// The error code of a JSON-RPC answer ("data.code"), "" when it is a result.
inline std::string error_code_of(const json& rpc_answer) {
    if (!rpc_answer.contains("error"))
        return "";
    return rpc_answer.at("error").at("data").at("code").get<std::string>();
}

inline std::string read_file(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
}

inline void write_file(const std::string& path, const std::string& data) {
    std::ofstream(path, std::ios::binary) << data;
}

inline std::string make_temp_dir(const std::string& tag) {
    std::string t =
        (fs::path(testing::TempDir()) / ("demd-" + tag + "-XXXXXX")).lexically_normal().string();
    if (::mkdtemp(t.data()) == nullptr)
        throw std::runtime_error("mkdtemp failed");
    return t;
}

// Polls pred until it holds or the timeout passes.
inline bool wait_for(const std::function<bool()>& pred, double seconds) {
    const auto end = Clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1000));
    while (Clock::now() < end) {
        if (pred())
            return true;
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return pred();
}

// fork + exec with stdout/stderr to files. Returns the pid.
inline pid_t spawn(const std::vector<std::string>& argv, const std::string& out_path,
                   const std::string& err_path,
                   const std::map<std::string, std::string>& env = {}) {
    std::vector<char*> args;
    for (const auto& a : argv)
        args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    const pid_t pid = ::fork();
    if (pid == 0) {
        const int o = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
        const int e = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
        ::dup2(o, 1);
        ::dup2(e, 2);
        const int n = ::open("/dev/null", O_RDONLY);
        ::dup2(n, 0);
        for (const auto& [k, v] : env)
            ::setenv(k.c_str(), v.c_str(), 1);
        ::execv(args[0], args.data());
        ::_exit(127);
    }
    return pid;
}

// Exit code, or 128 + signal; -1 on timeout (the process is killed).
inline int wait_exit(pid_t pid, double seconds) {
    const auto end = Clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1000));
    for (;;) {
        int status = 0;
        const pid_t r = ::waitpid(pid, &status, WNOHANG);
        if (r == pid)
            return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        if (Clock::now() > end) {
            ::kill(pid, SIGKILL);
            ::waitpid(pid, &status, 0);
            return -1;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
}

struct ClientResult {
    int code = -1;
    std::string out, err;
};

inline ClientResult run_client(const std::vector<std::string>& args,
                               const std::map<std::string, std::string>& env = {},
                               double timeout = 60) {
    static int counter = 0;
    const std::string base = testing::TempDir() + "/client-" + std::to_string(::getpid()) + "-" +
                             std::to_string(++counter);
    std::vector<std::string> argv = {DEM_CLIENT_BIN};
    argv.insert(argv.end(), args.begin(), args.end());
    const pid_t pid = spawn(argv, base + ".out", base + ".err", env);
    ClientResult r;
    r.code = wait_exit(pid, timeout);
    r.out = read_file(base + ".out");
    r.err = read_file(base + ".err");
    fs::remove(base + ".out");
    fs::remove(base + ".err");
    return r;
}

// A 4 x 4 x 4 lattice of unit spheres with gaps, in a box: they fall and collide.
inline json tiny_spec(std::int64_t max_steps = 3000, const std::string& name = "tiny",
                      int side = 4) {
    json positions = json::array();
    for (int i = 0; i < side; ++i)
        for (int j = 0; j < side; ++j)
            for (int k = 0; k < side; ++k)
                positions.push_back(
                    {i * 1.05 + 0.5, j * 1.05 + 0.5, k * 1.05 + 0.5 + 0.01 * ((i + j) % 2)});
    const double hi = side * 1.05 + 0.1;
    return {{"name", name},
            {"packing", {{"positions", positions}}},
            {"container", {{"type", "box"}, {"lo", {0, 0, 0}}, {"hi", {hi, hi, 10}}}},
            {"fixed", {{"boundary_distance", 0}}},
            {"run",
             {{"dt", 1e-3},
              {"max_steps", max_steps},
              {"threads", 1},
              {"stop", nullptr},
              {"sample_every", 100},
              {"checkpoint_every_seconds", 0.2}}}};
}

// One JSON-RPC connection: a request per line, answers read line by line.
class RpcConn {
public:
    explicit RpcConn(std::uint16_t port) : socket_(io_) {
        socket_.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    }
    void send_line(const std::string& line) { asio::write(socket_, asio::buffer(line + "\n")); }
    json read() {
        const std::size_t n = asio::read_until(socket_, buf_, '\n');
        std::string line(asio::buffers_begin(buf_.data()),
                         asio::buffers_begin(buf_.data()) + static_cast<std::ptrdiff_t>(n));
        buf_.consume(n);
        return json::parse(line);
    }
    // The answer to one request (notifications in between are collected).
    json call(const std::string& method, const json& params = json::object(),
              const std::optional<std::string>& token = std::nullopt) {
        json req = {{"jsonrpc", "2.0"}, {"id", ++id_}, {"method", method}, {"params", params}};
        if (token)
            req["token"] = *token;
        send_line(req.dump());
        for (;;) {
            json m = read();
            if (m.contains("method")) {
                notifications.push_back(m);
                continue;
            }
            return m;
        }
    }
    json raw(const std::string& line) {
        send_line(line);
        return read();
    }
    std::vector<json> notifications;
    tcp::socket& socket() { return socket_; }

private:
    asio::io_context io_;
    tcp::socket socket_;
    asio::streambuf buf_;
    int id_ = 0;
};

struct HttpResult {
    int status = 0;
    std::map<std::string, std::string> headers;
    std::string body;
    json json_body() const { return json::parse(body); }
};

inline HttpResult http_request(std::uint16_t port, http::verb verb, const std::string& target,
                               const std::string& body = "",
                               const std::map<std::string, std::string>& headers = {}) {
    asio::io_context io;
    tcp::socket s(io);
    s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    http::request<http::string_body> req{verb, target, 11};
    req.set(http::field::host, "127.0.0.1");
    for (const auto& [k, v] : headers)
        req.set(k, v);
    req.body() = body;
    if (verb != http::verb::get && verb != http::verb::head)
        req.prepare_payload();
    http::write(s, req);
    beast::flat_buffer buf;
    http::response_parser<http::string_body> parser;
    parser.body_limit(1u << 30);
    if (verb == http::verb::head)
        parser.skip(true);
    http::read(s, buf, parser);
    const auto& res = parser.get();
    HttpResult r;
    r.status = res.result_int();
    for (const auto& f : res)
        r.headers[std::string(f.name_string())] = std::string(f.value());
    r.body = res.body();
    return r;
}

// pids of dem-worker processes whose command line contains `needle`.
inline std::vector<pid_t> worker_pids_in(const std::string& needle) {
    std::vector<pid_t> out;
    DIR* d = ::opendir("/proc");
    if (d == nullptr)
        return out;
    while (dirent* e = ::readdir(d)) {
        const std::string name = e->d_name;
        if (name.find_first_not_of("0123456789") != std::string::npos)
            continue;
        std::string cmd = read_file("/proc/" + name + "/cmdline");
        for (char& c : cmd)
            if (c == '\0')
                c = ' ';
        if (cmd.find("dem-worker") != std::string::npos && cmd.find(needle) != std::string::npos)
            out.push_back(static_cast<pid_t>(std::stol(name)));
    }
    ::closedir(d);
    return out;
}

// A demd of its own, on 127.0.0.1 port 0.
class Daemon {
public:
    explicit Daemon(std::vector<std::string> extra = {}, std::string dir = "")
        : dir_(dir.empty() ? make_temp_dir("svc") : std::move(dir)), extra_(std::move(extra)) {}
    ~Daemon() {
        if (pid_ > 0) {
            ::kill(pid_, SIGKILL);
            int st = 0;
            ::waitpid(pid_, &st, 0);
        }
        // Workers of a killed demd stop on their own (PR_SET_PDEATHSIG); give them a moment.
        wait_for([&] { return worker_pids_in(data()).empty(); }, 10);
        std::error_code ec;
        if (!testing::Test::HasFailure() && std::getenv("DEMD_TEST_KEEP") == nullptr)
            fs::remove_all(dir_, ec); // kept for a look when the test failed
        else
            std::cerr << "demd test folder kept: " << dir_ << "\n";
    }
    Daemon(const Daemon&) = delete;
    Daemon& operator=(const Daemon&) = delete;

    void start() {
        std::vector<std::string> argv = {DEMD_BIN,
                                         "--data-dir",
                                         dir_ + "/data",
                                         "--rpc-listen",
                                         "127.0.0.1:0",
                                         "--http-listen",
                                         "127.0.0.1:0",
                                         "--worker-binary",
                                         DEM_WORKER_BIN,
                                         "--threads-per-worker",
                                         "1",
                                         "--shutdown-grace",
                                         "20"};
        argv.insert(argv.end(), extra_.begin(), extra_.end());
        pid_ = spawn(argv, dir_ + "/demd.out", dir_ + "/demd.err");
        const std::string info = dir_ + "/data/demd.json";
        const bool up = wait_for(
            [&] {
                try {
                    const json j = json::parse(read_file(info));
                    if (j.at("pid") != pid_)
                        return false; // a stale file of a killed demd
                    rpc_port = j.at("rpc").at("port").get<std::uint16_t>();
                    http_port = j.at("http").at("port").get<std::uint16_t>();
                    return true;
                } catch (const std::exception&) {
                    int st = 0;
                    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
                        pid_ = -1;
                        throw std::runtime_error("demd exited at start: " + log());
                    }
                    return false;
                }
            },
            20);
        if (!up)
            throw std::runtime_error("demd did not start: " + log());
    }

    void kill9() {
        ::kill(pid_, SIGKILL);
        int st = 0;
        ::waitpid(pid_, &st, 0);
        pid_ = -1;
    }

    int terminate(double timeout = 30) {
        ::kill(pid_, SIGTERM);
        const int code = wait_exit(pid_, timeout);
        pid_ = -1;
        return code;
    }

    std::string log() const { return read_file(dir_ + "/demd.err"); }
    std::string data() const { return dir_ + "/data"; }
    std::string job_dir(const std::string& id) const { return data() + "/jobs/" + id; }
    std::string server() const { return "127.0.0.1:" + std::to_string(rpc_port); }
    pid_t pid() const { return pid_; }

    // job.status until the job is in a final state (or the timeout passes).
    json wait_final(const std::string& id, double seconds = 60) {
        RpcConn c(rpc_port);
        json job;
        wait_for(
            [&] {
                job = c.call("job.status", {{"id", id}}, token).at("result");
                const std::string s = job.at("state");
                return s == "succeeded" || s == "failed" || s == "cancelled";
            },
            seconds);
        return job;
    }

    json status(const std::string& id) {
        RpcConn c(rpc_port);
        return c.call("job.status", {{"id", id}}, token).at("result");
    }

    std::uint16_t rpc_port = 0, http_port = 0;
    std::optional<std::string> token;

private:
    std::string dir_;
    std::vector<std::string> extra_;
    pid_t pid_ = -1;
};

// Sends these bytes on a new connection and returns all the server answers until it closes it.
inline std::string exchange_raw(std::uint16_t port, const std::string& bytes) {
    asio::io_context io;
    tcp::socket s(io);
    s.connect(tcp::endpoint(asio::ip::make_address("127.0.0.1"), port));
    asio::write(s, asio::buffer(bytes));
    std::string text;
    boost::system::error_code ec;
    std::array<char, 4096> buf{};
    for (;;) {
        const std::size_t n = s.read_some(asio::buffer(buf), ec);
        text.append(buf.data(), n);
        if (ec)
            break;
    }
    return text;
}

// The whole Server-Sent Events stream of a job (headers included), until the server closes it.
inline std::string read_events(std::uint16_t port, const std::string& id) {
    return exchange_raw(port,
                        "GET /v1/jobs/" + id +
                            "/events HTTP/1.1\r\nHost: x\r\nAccept: text/event-stream\r\n\r\n");
}

// pids of dem-worker processes whose command line names this job folder.
inline std::vector<pid_t> worker_pids(const std::string& job_dir) {
    return worker_pids_in(job_dir + " ");
}

} // namespace demd_test
