// rpc-latency: request latency of one JSON-RPC method against a running demd (the numbers in
// docs/service.md). Each of C connections sends N requests one after the other and times each
// round trip; prints the median, p90, p99 and the total rate.
//
//   rpc-latency --server 127.0.0.1:8740 [--method job.status] [--id JOB] [--requests 20000]
//               [--connections 1] [--token T]
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read_until.hpp>
#include <boost/asio/streambuf.hpp>
#include <boost/asio/write.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;

int main(int argc, char** argv) {
    std::string server = "127.0.0.1:8740", method = "job.status", id, token;
    long requests = 20000;
    int connections = 1;
    for (int k = 1; k + 1 < argc; k += 2) {
        const std::string a = argv[k], v = argv[k + 1];
        if (a == "--server")
            server = v;
        else if (a == "--method")
            method = v;
        else if (a == "--id")
            id = v;
        else if (a == "--requests")
            requests = std::stol(v);
        else if (a == "--connections")
            connections = std::stoi(v);
        else if (a == "--token")
            token = v;
        else {
            std::cerr << "rpc-latency: unknown option " << a << "\n";
            return 64;
        }
    }
    const auto colon = server.rfind(':');
    const std::string host = server.substr(0, colon), port = server.substr(colon + 1);
    nlohmann::json req = {{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}};
    if (!id.empty())
        req["params"] = {{"id", id}};
    if (!token.empty())
        req["token"] = token;
    const std::string line = req.dump() + "\n";

    std::vector<double> all;
    std::mutex m;
    long errors = 0;
    const auto t0 = Clock::now();
    std::vector<std::thread> threads;
    for (int c = 0; c < connections; ++c) {
        threads.emplace_back([&] {
            asio::io_context io;
            tcp::socket s(io);
            tcp::resolver r(io);
            asio::connect(s, r.resolve(host, port));
            s.set_option(tcp::no_delay(true));
            asio::streambuf buf;
            std::vector<double> mine;
            mine.reserve(static_cast<std::size_t>(requests));
            long bad = 0;
            for (long i = 0; i < requests; ++i) {
                const auto a = Clock::now();
                asio::write(s, asio::buffer(line));
                const std::size_t n = asio::read_until(s, buf, '\n');
                const auto b = Clock::now();
                const std::string answer(asio::buffers_begin(buf.data()),
                                         asio::buffers_begin(buf.data()) +
                                             static_cast<std::ptrdiff_t>(n));
                buf.consume(n);
                if (answer.find("\"result\"") == std::string::npos)
                    ++bad;
                mine.push_back(std::chrono::duration<double, std::micro>(b - a).count());
            }
            std::lock_guard lock(m);
            all.insert(all.end(), mine.begin(), mine.end());
            errors += bad;
        });
    }
    for (auto& t : threads)
        t.join();
    const double secs = std::chrono::duration<double>(Clock::now() - t0).count();
    std::sort(all.begin(), all.end());
    auto pct = [&](double p) {
        return all[std::min(all.size() - 1,
                            static_cast<std::size_t>(p * static_cast<double>(all.size())))];
    };
    std::printf("%s x %zu over %d connection(s): median %.0f us, p90 %.0f us, p99 %.0f us, "
                "max %.0f us; %.0f requests/s; %ld errors\n",
                method.c_str(), all.size(), connections, pct(0.5), pct(0.9), pct(0.99), all.back(),
                static_cast<double>(all.size()) / secs, errors);
    return errors == 0 ? 0 : 1;
}
