// The API's methods, apart from any transport: JSON-RPC calls them by name, the HTTP routes map
// onto the same names (http_routes.hpp). Each call checks its parameters, does the pure work
// (spec validation, packing parsing, file reads, hashing) on the file pool, and the store work
// on the service strand; the reply is called exactly once, on any thread.
#pragma once

#include "server/daemon/errors.hpp"
#include "server/daemon/files.hpp"
#include "server/daemon/service.hpp"

#include <nlohmann/json.hpp>

#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace dem::server::daemon {

class Metrics;

class Api {
public:
    Api(Service& service, FileService& files, Metrics& metrics, const Config& config);

    bool token_required() const { return !config_.token.empty(); }
    // Constant-time comparison with the configured token (true when none is configured).
    bool authorized(const std::optional<std::string>& token) const;

    // ping, version, job.submit, job.status, job.list, job.cancel, job.files, job.fetch,
    // input.upload. Unknown methods answer method_not_found.
    void call(const std::string& method, const nlohmann::json& params, Reply reply);
    static const std::vector<std::string>& methods(); // job.watch included

    // job.watch / SSE: on_event(kind, job) runs on the service strand ("state", "progress",
    // "end"); started(error, token) once subscribed (token 0: the job had already ended).
    using Started = std::function<void(std::optional<ApiError>, std::uint64_t)>;
    void watch(const nlohmann::json& params, Service::WatchFn on_event, Started started);
    void unwatch(std::uint64_t token);

    // HTTP GET of a job file: checks the name and the job, opens it on the file pool.
    using Opened = std::function<void(std::optional<ApiError>, std::optional<OpenFile>)>;
    void open_job_file(const std::string& id, const std::string& name, Opened done);

    void metrics_text(std::function<void(std::string)> done);
    void health(Reply reply);

private:
    void submit(const nlohmann::json& params, Reply reply);
    void upload(const nlohmann::json& params, Reply reply);
    void files(const nlohmann::json& params, Reply reply);
    void fetch(const nlohmann::json& params, Reply reply);

    // Runs f on the service strand; ApiError and other exceptions become the reply.
    void on_strand(Reply reply, std::function<Outcome()> f);
    void on_pool(Reply reply, std::function<void(Reply)> f);

    Service& service_;
    FileService& files_;
    Metrics& metrics_;
    const Config& config_;
};

// Maps a proto::SpecError's field and message to bad_spec / bad_packing / limit_exceeded.
ApiError spec_error(const std::string& field, const std::string& message);
// A job id as demd makes them; anything else cannot name a job.
bool is_valid_id(std::string_view id);

} // namespace dem::server::daemon
