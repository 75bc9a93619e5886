// demd: the DEM job daemon (docs/service.md).
#include "proto/version.hpp"
#include "proto/worker_protocol.hpp"
#include "server/daemon/api.hpp"
#include "server/daemon/config.hpp"
#include "server/daemon/connections.hpp"
#include "server/daemon/files.hpp"
#include "server/daemon/http_server.hpp"
#include "server/daemon/log.hpp"
#include "server/daemon/metrics.hpp"
#include "server/daemon/rpc_server.hpp"
#include "server/daemon/run_command.hpp"
#include "server/daemon/service.hpp"
#include "server/daemon/util.hpp"

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/signal_set.hpp>

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <csignal>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <thread>

namespace fs = std::filesystem;
using namespace dem::server::daemon;
using nlohmann::json;

namespace {

enum { exit_ok = 0, exit_runtime = 1, exit_config = 2 };

// Descriptors 0-2 must be open, or pipes and sockets would land on them.
void ensure_std_fds() {
    for (int fd = 0; fd <= 2; ++fd) {
        if (::fcntl(fd, F_GETFD) < 0) {
            const int n = ::open("/dev/null", O_RDWR);
            if (n >= 0 && n != fd) {
                ::dup2(n, fd);
                ::close(n);
            }
        }
    }
}

void make_dir(const std::string& path) {
    std::error_code ec;
    fs::create_directories(path, ec);
    if (ec)
        throw std::runtime_error("cannot create '" + path + "': " + ec.message());
    ::chmod(path.c_str(), 0750);
}

json endpoint_json(const Endpoint& e, std::uint16_t port) {
    if (!e.enabled)
        return nullptr;
    return {{"host", e.host}, {"port", port}};
}

// The vector path the local workers take (dem-worker --vector-path), asked once at the start: a
// DEM_ISA this CPU lacks, or a worker binary that does not run here, is a configuration error
// now rather than the failure of every job. Throws ConfigError.
std::string local_vector_path(const Config& config) {
    const std::string flag(dem::proto::worker::flag::vector_path);
    const CommandResult r = run_command({config.worker_binary, flag}, 30);
    std::string why = r.err;
    while (!why.empty() && (why.back() == '\n' || why.back() == '\r'))
        why.pop_back();
    if (const auto nl = why.rfind('\n'); nl != std::string::npos)
        why = why.substr(nl + 1);
    if (r.status != 0)
        throw ConfigError(
            "worker binary '" + config.worker_binary + "' " + flag + " failed (" +
            (r.status < 0 ? std::string("did not run") : "exit " + std::to_string(r.status)) +
            (why.empty() ? "" : ": " + why) + ")");
    try {
        return json::parse(r.out).at("isa").get<std::string>();
    } catch (const json::exception&) {
        throw ConfigError("worker binary '" + config.worker_binary + "' " + flag +
                          " printed no vector path: '" + r.out + "'");
    }
}

} // namespace

int main(int argc, char** argv) {
    ensure_std_fds();
    ::signal(SIGPIPE, SIG_IGN);
    Config config;
    std::string vector_path = "chosen on each node"; // the Slurm executor's workers
    try {
        auto parsed = parse_command_line(argc, argv);
        if (!parsed)
            return exit_ok;
        config = std::move(*parsed);
        finish_config(config, argv[0]);
        if (config.executor == ExecutorKind::local)
            vector_path = local_vector_path(config);
    } catch (const ConfigError& e) {
        std::cerr << "demd: " << e.what() << '\n';
        return exit_config;
    }

    int lock_fd = -1;
    try {
        config.data_dir = fs::absolute(config.data_dir).lexically_normal().string();
        while (config.data_dir.size() > 1 && config.data_dir.back() == '/')
            config.data_dir.pop_back();
        make_dir(config.data_dir);
        make_dir(config.data_dir + "/jobs");
        make_dir(config.data_dir + "/inputs");
        const std::string lock_path = config.data_dir + "/demd.lock";
        lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0640);
        if (lock_fd < 0)
            throw std::runtime_error("cannot open '" + lock_path + "': " + std::strerror(errno));
        if (::flock(lock_fd, LOCK_EX | LOCK_NB) != 0)
            throw std::runtime_error("another demd is using '" + config.data_dir + "'");
    } catch (const std::exception& e) {
        std::cerr << "demd: " << e.what() << '\n';
        return exit_runtime;
    }

    try {
        asio::io_context io(config.io_threads);
        auto work = asio::make_work_guard(io);
        Metrics metrics;
        FileService files(1);
        Service service(io, config, metrics);
        service.start();
        Api api(service, files, metrics, config);
        ConnectionLimiter limiter(config.max_connections);
        RpcServer rpc(io, api, config, metrics, limiter);
        HttpServer http(io, api, config, metrics, limiter);
        try {
            if (config.rpc.enabled)
                rpc.listen(config.rpc);
            if (config.http.enabled)
                http.listen(config.http);
        } catch (const boost::system::system_error& e) {
            throw std::runtime_error("cannot listen: " + std::string(e.what()));
        }

        const json info = {{"pid", ::getpid()},
                           {"version", dem::proto::version()},
                           {"data_dir", config.data_dir},
                           {"rpc", endpoint_json(config.rpc, rpc.port())},
                           {"http", endpoint_json(config.http, http.port())},
                           {"started_at", format_rfc3339(now_ms())}};
        const std::string info_path = config.data_dir + "/demd.json";
        write_file_atomically(info_path, info.dump(2) + "\n");
        Endpoint rpc_at = config.rpc, http_at = config.http;
        rpc_at.port = rpc.port();
        http_at.port = http.port();
        std::cout << "demd " << dem::proto::version() << ": rpc " << rpc_at.to_string() << " http "
                  << http_at.to_string() << " data " << config.data_dir << std::endl;
        log_info("listening: rpc " + rpc_at.to_string() + ", http " + http_at.to_string() + "; " +
                 std::to_string(config.workers) + " worker(s) x " +
                 std::to_string(config.threads_per_worker) + " thread(s), vector path " +
                 vector_path + (config.token.empty() ? "" : "; token required"));

        // Graceful stop: stop accepting, let running workers checkpoint (their jobs go back to
        // the queue), then close the connections and let run() drain.
        // The signal handler and the end of the stop run on one strand, so the handler has
        // re-armed its wait before the stop can cancel it (with two I/O threads the stop could
        // otherwise finish first, and the re-armed wait would keep run() from returning).
        auto main_strand = asio::make_strand(io);
        asio::signal_set signals(main_strand, SIGTERM, SIGINT);
        int stops = 0;
        std::function<void()> wait_signal;
        wait_signal = [&] {
            signals.async_wait([&](const boost::system::error_code& ec, int sig) {
                if (ec)
                    return;
                ++stops;
                if (stops == 1) {
                    log_info(std::string("stopping (") + (sig == SIGINT ? "SIGINT" : "SIGTERM") +
                             "): running jobs checkpoint and stay queued");
                    rpc.stop_accepting();
                    http.stop_accepting();
                    asio::post(service.strand(), [&] {
                        service.shutdown([&] {
                            asio::post(main_strand, [&] {
                                rpc.close_all();
                                http.close_all();
                                boost::system::error_code ignored;
                                signals.cancel(ignored);
                                work.reset();
                            });
                        });
                    });
                } else {
                    log_warning("second stop signal: killing the workers now");
                    asio::post(service.strand(), [&] { service.kill_all(); });
                }
                wait_signal();
            });
        };
        wait_signal();

        // An exception out of a handler would end run() and with it the daemon: log it and go
        // on serving (the handlers answer a client's errors themselves; this is the last net).
        auto run_io = [&io] {
            for (;;) {
                try {
                    io.run();
                    return;
                } catch (const std::exception& e) {
                    log_error(std::string("internal error in a handler, demd goes on: ") +
                              e.what());
                }
            }
        };
        std::vector<std::thread> threads;
        for (int k = 1; k < config.io_threads; ++k)
            threads.emplace_back(run_io);
        run_io();
        for (auto& t : threads)
            t.join();
        files.stop();
        std::error_code ec;
        fs::remove(info_path, ec);
        log_info("stopped");
    } catch (const std::exception& e) {
        log_error(e.what());
        return exit_runtime;
    }
    ::close(lock_fd);
    return exit_ok;
}
