#include "client/options.hpp"

#include <cstdlib>
#include <fstream>
#include <sstream>

namespace dem::client {

std::int64_t integer_option(const std::string& option, const std::string& value) {
    std::size_t used = 0;
    long long v = 0;
    try {
        v = std::stoll(value, &used);
    } catch (const std::exception&) {
        used = 0;
    }
    if (value.empty() || used != value.size())
        throw UsageError(option + ": expected an integer, got '" + value + "'");
    return v;
}

std::string read_file(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    if (!f)
        throw std::runtime_error("cannot read '" + path + "'");
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
}

Options parse_options(int argc, char** argv) {
    Options o;
    const char* env_server = std::getenv("DEM_SERVER");
    o.server = env_server && *env_server ? env_server : "127.0.0.1:8740";
    if (const char* t = std::getenv("DEM_TOKEN"); t && *t)
        o.token = t;
    for (int k = 1; k < argc; ++k) {
        const std::string a = argv[k];
        if (a == "--server" || a == "--token-file") {
            if (k + 1 >= argc)
                throw UsageError(a + " needs a value");
            const std::string v = argv[++k];
            if (a == "--server") {
                o.server = v;
            } else {
                std::string t = read_file(v);
                while (!t.empty() && (t.back() == '\n' || t.back() == '\r' || t.back() == ' '))
                    t.pop_back();
                o.token = t.substr(0, t.find('\n'));
            }
        } else if (a == "--json") {
            o.json_output = true;
        } else if (a == "--help" || a == "-h") {
            o.command = "help";
        } else if (a == "--version") {
            o.command = "client-version";
        } else if (o.command.empty()) {
            o.command = a;
        } else {
            o.args.push_back(a);
        }
    }
    return o;
}

} // namespace dem::client
