#include "server/daemon/sweep_table.hpp"

#include "server/daemon/util.hpp"

#include <map>

namespace dem::server::daemon {

using nlohmann::json;

namespace {

// Each kind's headline keys, as summary.json's stages name them (docs/results.md). "precursors"
// counts the list; "*_after_taps" read the last tap.
const std::map<std::string, std::vector<std::string>>& stage_headlines() {
    static const std::map<std::string, std::vector<std::string>> table = {
        {"tilt", {"avalanche_angle", "sliding_fraction_before", "precursors"}},
        {"compress", {"final_strain", "final_stress", "tangent_modulus", "residual_strain"}},
        {"tap", {"packing_fraction_after_taps", "contact_number_after_taps"}},
    };
    return table;
}

std::vector<std::string> stage_kinds(const JobRecord& job) {
    std::vector<std::string> kinds;
    const json spec = parse_json_or_null(job.spec);
    if (!spec.is_object() || !spec.contains("protocol") || !spec["protocol"].is_array())
        return kinds;
    for (const json& stage : spec["protocol"])
        kinds.push_back(stage.is_object() && stage.contains("kind") && stage["kind"].is_string()
                            ? stage["kind"].get<std::string>()
                            : "");
    return kinds;
}

json value_at(const json& o, const char* key) {
    return o.is_object() && o.contains(key) ? o[key] : json(nullptr);
}

json stage_value(const json& stage, const std::string& key) {
    if (!stage.is_object())
        return nullptr;
    if (key == "precursors") {
        const json p = value_at(stage, "precursors");
        return p.is_array() ? json(p.size()) : json(nullptr);
    }
    const std::string suffix = "_after_taps";
    if (key.size() > suffix.size() &&
        key.compare(key.size() - suffix.size(), suffix.size(), suffix) == 0) {
        const json taps = value_at(stage, "taps");
        if (!taps.is_array() || taps.empty())
            return nullptr;
        return value_at(taps.back(), key.substr(0, key.size() - suffix.size()).c_str());
    }
    return value_at(stage, key.c_str());
}

std::string csv_field(const json& v) {
    std::string s;
    if (v.is_null())
        return "";
    s = v.is_string() ? v.get<std::string>() : v.dump();
    if (s.find_first_of(",\"\r\n") == std::string::npos)
        return s;
    std::string quoted = "\"";
    for (const char c : s)
        quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
    return quoted + "\"";
}

} // namespace

std::vector<StageColumn> stage_columns(const std::vector<JobRecord>& jobs) {
    // The longest protocol's kinds, stage by stage (children of one sweep share theirs unless
    // the protocol itself is swept; then the first kind seen at an index names its columns).
    std::vector<std::string> kinds;
    for (const JobRecord& j : jobs) {
        const std::vector<std::string> k = stage_kinds(j);
        for (std::size_t i = kinds.size(); i < k.size(); ++i)
            kinds.push_back(k[i]);
    }
    std::map<std::string, int> seen;
    for (const std::string& k : kinds)
        ++seen[k];
    std::vector<StageColumn> out;
    for (std::size_t i = 0; i < kinds.size(); ++i) {
        const auto it = stage_headlines().find(kinds[i]);
        if (it == stage_headlines().end())
            continue;
        for (const std::string& key : it->second)
            out.push_back(
                {seen[kinds[i]] > 1 ? "stage" + std::to_string(i) + "." + key : key, i, key});
    }
    return out;
}

json job_headline(const JobRecord& job, const std::vector<StageColumn>& stages) {
    const json s = parse_json_or_null(job.summary);
    const json analysis = value_at(s, "analysis");
    json h = {{"steps", value_at(s, "steps")},
              {"stop_reason", job.stop_reason ? json(*job.stop_reason) : json(nullptr)},
              {"final_mean_height", value_at(s, "final_mean_height")},
              {"contact_number", value_at(analysis, "contact_number_interior")},
              {"packing_fraction", value_at(analysis, "packing_fraction_final")},
              {"pressure", value_at(analysis, "pressure")}};
    const json list = value_at(s, "stages");
    for (const StageColumn& c : stages) {
        // summary.stages lists the stages that started, in order: index k is stage k.
        const json stage = list.is_array() && c.stage < list.size() ? list[c.stage] : json();
        h[c.column] = stage_value(stage, c.key);
    }
    return h;
}

std::string sweep_csv(const std::vector<std::string>& parameter_paths,
                      const std::vector<JobRecord>& jobs) {
    const std::vector<StageColumn> stages = stage_columns(jobs);
    std::vector<std::string> headline = {"steps",          "stop_reason",      "final_mean_height",
                                         "contact_number", "packing_fraction", "pressure"};
    for (const StageColumn& c : stages)
        headline.push_back(c.column);
    std::string out;
    auto row = [&](const std::vector<std::string>& fields) {
        for (std::size_t k = 0; k < fields.size(); ++k)
            out += (k ? "," : "") + fields[k];
        out += "\r\n";
    };
    std::vector<std::string> header;
    for (const std::string& p : parameter_paths)
        header.push_back(csv_field(p));
    header.emplace_back("id");
    header.emplace_back("state");
    for (const std::string& h : headline)
        header.push_back(csv_field(h));
    row(header);
    for (const JobRecord& j : jobs) {
        const json params = parse_json_or_null(j.parameters);
        const json h = job_headline(j, stages);
        std::vector<std::string> fields;
        for (const std::string& p : parameter_paths)
            fields.push_back(csv_field(value_at(params, p.c_str())));
        fields.push_back(csv_field(j.id));
        fields.push_back(csv_field(j.state));
        for (const std::string& name : headline)
            fields.push_back(csv_field(h[name]));
        row(fields);
    }
    return out;
}

} // namespace dem::server::daemon
