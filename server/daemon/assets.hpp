// The files demd serves from its own binary: the dashboard (server/dashboard/), the OpenAPI
// document and the job spec's JSON Schema (proto/). Embedded at build time
// (cmake/embed_assets.cmake), so the daemon needs no files and no network to serve them.
#pragma once

#include <string_view>
#include <vector>

namespace dem::server::daemon {

struct Asset {
    std::string_view name;         // "dashboard/app.js", "openapi.json"
    std::string_view content_type; // from the extension
    std::string_view bytes;
    std::string_view etag; // the SHA-256 of the bytes, quoted
};

const std::vector<Asset>& embedded_assets();
// The asset of that name, or nullptr.
const Asset* find_asset(std::string_view name);

} // namespace dem::server::daemon
