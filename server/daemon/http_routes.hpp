// The HTTP API's routes (docs/service.md), as a pure function from method and target to what to do,
// kept apart from the transport (http_server.cpp) so that it can be tested alone.
//
//   POST /v1/jobs                        job.submit (body: {"spec", "priority", "idempotency_key"})
//   GET  /v1/jobs?state=&name=&sweep=&since=&limit=&cursor=    job.list
//   GET  /v1/jobs/{id}                   job.status
//   DELETE /v1/jobs/{id}                 job.delete
//   POST /v1/jobs/{id}/cancel            job.cancel
//   GET  /v1/jobs/{id}/files             job.files
//   GET  /v1/jobs/{id}/files/{name}      the file (HEAD too; Range: bytes=...)
//   GET  /v1/jobs/{id}/events            Server-Sent Events until the job ends
//   POST /v1/inputs                      input.upload (body: the packing text)
//   POST /v1/sweeps                      sweep.submit (body: {"spec", "parameters", "mode", ...})
//   GET  /v1/sweeps?limit=&cursor=       sweep.list
//   GET  /v1/sweeps/{id}                 sweep.status
//   DELETE /v1/sweeps/{id}               sweep.delete
//   POST /v1/sweeps/{id}/cancel          sweep.cancel
//   GET  /v1/sweeps/{id}/table.csv       sweep.table, answered as text/csv
//   GET  /v1/health                      health (no token needed)
//   GET  /metrics                        Prometheus text format
#pragma once

#include "server/daemon/errors.hpp"

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <string_view>

namespace dem::server::daemon {

struct HttpRoute {
    enum class Kind { api, file, events, health, metrics, error };
    Kind kind = Kind::error;
    std::string pattern = "unknown"; // for metrics: "/v1/jobs/{id}"
    std::string method;              // Kind::api: the API method
    nlohmann::json params = nlohmann::json::object();
    enum class Body { none, json_params, packing_text } body = Body::none;
    enum class Answer { json, csv } answer = Answer::json; // csv: the result's "csv" as text/csv
    std::string id;                                        // Kind::file, Kind::events
    std::string file;                                      // Kind::file
    bool head = false;
    std::optional<ApiError> error; // Kind::error
};

HttpRoute route_request(std::string_view verb, std::string_view target);

// Percent-decoding of a path segment or query component (plus_is_space for queries). nullopt
// for bad escapes or a decoded NUL.
std::optional<std::string> percent_decode(std::string_view s, bool plus_is_space);

} // namespace dem::server::daemon
