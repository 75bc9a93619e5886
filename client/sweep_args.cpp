#include "client/sweep_args.hpp"

#include <vector>

namespace dem::client {

using nlohmann::json;

std::pair<std::string, json> parse_set_option(const std::string& text) {
    const auto eq = text.find('=');
    if (eq == std::string::npos || eq == 0)
        throw SetOptionError("--set: expected PATH=V1,V2,... (such as model.kn=1e5,1e6), got '" +
                             text + "'");
    const std::string path = text.substr(0, eq);
    const std::string list = text.substr(eq + 1);
    std::vector<std::string> items;
    std::string item;
    int depth = 0;
    bool quoted = false;
    for (std::size_t k = 0; k < list.size(); ++k) {
        const char c = list[k];
        if (quoted) {
            if (c == '\\' && k + 1 < list.size()) {
                item += c;
                item += list[++k];
                continue;
            }
            quoted = c != '"';
        } else if (c == '"') {
            quoted = true;
        } else if (c == '[' || c == '{') {
            ++depth;
        } else if ((c == ']' || c == '}') && depth > 0) {
            --depth;
        } else if (c == ',' && depth == 0) {
            items.push_back(item);
            item.clear();
            continue;
        }
        item += c;
    }
    items.push_back(item);
    json values = json::array();
    for (const std::string& v : items) {
        if (v.empty())
            throw SetOptionError("--set " + path + ": an empty value in '" + list + "'");
        const json parsed = json::parse(v, nullptr, false);
        values.push_back(parsed.is_discarded() ? json(v) : parsed);
    }
    return {path, values};
}

} // namespace dem::client
