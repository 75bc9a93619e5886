#include "server/daemon/util.hpp"

#include <openssl/crypto.h>

#include <chrono>
#include <fstream>
#include <stdexcept>
#include <vector>

namespace dem::server::daemon {

nlohmann::json parse_json_or_null(const std::optional<std::string>& text) {
    if (!text)
        return nullptr;
    nlohmann::json j = nlohmann::json::parse(*text, nullptr, false);
    return j.is_discarded() ? nlohmann::json(nullptr) : j;
}

std::string sha256_file(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    if (!f)
        throw std::runtime_error("cannot open '" + path + "'");
    Sha256 h;
    std::vector<char> buf(1 << 16);
    while (f) {
        f.read(buf.data(), static_cast<std::streamsize>(buf.size()));
        h.update(buf.data(), static_cast<std::size_t>(f.gcount()));
    }
    if (f.bad())
        throw std::runtime_error("cannot read '" + path + "'");
    return h.hex();
}

std::int64_t now_ms() {
    using namespace std::chrono;
    return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

bool constant_time_equal(std::string_view a, std::string_view b) {
    Sha256 ha, hb;
    ha.update(a);
    hb.update(b);
    const auto da = ha.digest(), db = hb.digest();
    return CRYPTO_memcmp(da.data(), db.data(), da.size()) == 0;
}

} // namespace dem::server::daemon
