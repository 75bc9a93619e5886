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
#include <string_view>
#include <vector>

namespace dem::server::daemon {

class Metrics;
class Params; // a call's named parameters, checked against its method's list (api.cpp)

class Api {
public:
    Api(Service& service, FileService& files, Metrics& metrics, const Config& config);

    bool token_required() const { return !config_.token.empty(); }
    // Constant-time comparison with the configured token (true when none is configured).
    bool authorized(const std::optional<std::string>& token) const;

    // One JSON-RPC method (docs/service.md): its name, the parameters it takes (any other is
    // invalid_params) and its handler. job.watch has none: it streams notifications, so the
    // JSON-RPC session serves it through watch().
    struct Method {
        std::string_view name;
        std::vector<std::string_view> params;
        void (Api::*handle)(const Params&, Reply);
    };
    static const std::vector<Method>& method_table();
    static const Method* find_method(std::string_view name); // nullptr: no such method
    static const std::vector<std::string>& methods();        // the table's names

    // Calls the method named; an unknown one answers method_not_found.
    void call(const std::string& method, const nlohmann::json& params, Reply reply);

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
    void ping(const Params& p, Reply reply);
    void version(const Params& p, Reply reply);
    void submit(const Params& p, Reply reply);
    void status(const Params& p, Reply reply);
    void list(const Params& p, Reply reply);
    void cancel(const Params& p, Reply reply);
    void remove(const Params& p, Reply reply); // job.delete
    void sweep_submit(const Params& p, Reply reply);
    void sweep_status(const Params& p, Reply reply);
    void sweep_list(const Params& p, Reply reply);
    void sweep_cancel(const Params& p, Reply reply);
    void sweep_delete(const Params& p, Reply reply);
    void sweep_table(const Params& p, Reply reply);

    // A job spec checked as job.submit checks it (off the strand); throws ApiError.
    PreparedSubmit prepare_submit(const nlohmann::json& spec) const;
    void files(const Params& p, Reply reply);
    void fetch(const Params& p, Reply reply);
    void series(const Params& p, Reply reply);   // job.series
    void analysis(const Params& p, Reply reply); // job.analysis
    void upload(const Params& p, Reply reply);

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
