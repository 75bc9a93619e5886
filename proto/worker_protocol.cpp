#include "proto/worker_protocol.hpp"

namespace dem::proto::worker {

using nlohmann::json;

namespace {

template <class... F>
struct Overloaded : F... {
    using F::operator()...;
};
template <class... F>
Overloaded(F...) -> Overloaded<F...>;

// Reads member `key` of `j` into `out` when present and of the right kind; false when it is
// present with another kind. Absent members keep their defaults.
template <class T>
bool read(const json& j, const char* key, T& out) {
    const auto it = j.find(key);
    if (it == j.end())
        return true;
    if constexpr (std::is_same_v<T, std::string>) {
        if (!it->is_string())
            return false;
    } else if constexpr (std::is_integral_v<T>) {
        if (!it->is_number_integer())
            return false;
    } else {
        if (!it->is_number())
            return false;
    }
    out = it->get<T>();
    return true;
}

} // namespace

std::optional<Exit> exit_from_code(int status) {
    if (status < code(Exit::ok) || status > code(Exit::suspended))
        return std::nullopt;
    return static_cast<Exit>(status);
}

std::string_view event_name(const Event& e) {
    return std::visit(Overloaded{
                          [](const StartEvent&) { return std::string_view("start"); },
                          [](const ResumedEvent&) { return std::string_view("resumed"); },
                          [](const ProgressEvent&) { return std::string_view("progress"); },
                          [](const CheckpointEvent&) { return std::string_view("checkpoint"); },
                          [](const EndEvent&) { return std::string_view("end"); },
                          [](const ErrorEvent&) { return std::string_view("error"); },
                      },
                      e);
}

json progress_json(const ProgressEvent& p) {
    json j = {{"step", p.step},
              {"time", p.time},
              {"kinetic_energy", p.kinetic_energy},
              {"mean_height", p.mean_height},
              {"mean_height_normalised", p.mean_height_normalised},
              {"max_velocity", p.max_velocity},
              {"max_force", p.max_force},
              {"fraction", p.fraction},
              {"steps_per_second", p.steps_per_second},
              {"eta_seconds", p.eta_seconds}};
    if (p.stage) {
        json s = {{"index", p.stage->index}, {"kind", p.stage->kind}, {"name", p.stage->name}};
        if (!p.stage->quantity.empty())
            s[p.stage->quantity] = p.stage->value;
        j["stage"] = std::move(s);
    }
    return j;
}

json to_json(const Event& e) {
    json j = std::visit(Overloaded{
                            [](const StartEvent& s) -> json {
                                return {{"spheres", s.spheres},
                                        {"mobile", s.mobile},
                                        {"dt", s.dt},
                                        {"threads", s.threads},
                                        {"max_steps", s.max_steps}};
                            },
                            [](const ResumedEvent& r) -> json {
                                return {{"step", r.step}};
                            },
                            [](const ProgressEvent& p) { return progress_json(p); },
                            [](const CheckpointEvent& c) -> json {
                                return {{"step", c.step}};
                            },
                            [](const EndEvent& end) -> json {
                                return {{"summary", end.summary}};
                            },
                            [](const ErrorEvent& err) {
                                json o = err.details.is_object() ? err.details : json::object();
                                o["code"] = err.code;
                                o["message"] = err.message;
                                return o;
                            },
                        },
                        e);
    j["event"] = std::string(event_name(e));
    return j;
}

std::string to_line(const Event& e) {
    // dump() escapes control characters, so the line has no newline inside.
    std::string s = to_json(e).dump(-1, ' ', false, json::error_handler_t::replace);
    s += '\n';
    return s;
}

std::optional<Event> parse_event(std::string_view line) {
    json j;
    try {
        j = json::parse(line.begin(), line.end());
    } catch (const json::exception&) {
        return std::nullopt;
    }
    if (!j.is_object())
        return std::nullopt;
    const auto kind = j.find("event");
    if (kind == j.end() || !kind->is_string())
        return std::nullopt;
    const std::string& name = kind->get_ref<const std::string&>();
    bool ok = true;
    if (name == "start") {
        StartEvent s;
        ok = read(j, "spheres", s.spheres) && read(j, "mobile", s.mobile) && read(j, "dt", s.dt) &&
             read(j, "threads", s.threads) && read(j, "max_steps", s.max_steps);
        return ok ? std::optional<Event>(s) : std::nullopt;
    }
    if (name == "resumed") {
        ResumedEvent r;
        return read(j, "step", r.step) ? std::optional<Event>(r) : std::nullopt;
    }
    if (name == "progress") {
        ProgressEvent p;
        ok = read(j, "step", p.step) && read(j, "time", p.time) &&
             read(j, "kinetic_energy", p.kinetic_energy) && read(j, "mean_height", p.mean_height) &&
             read(j, "mean_height_normalised", p.mean_height_normalised) &&
             read(j, "max_velocity", p.max_velocity) && read(j, "max_force", p.max_force) &&
             read(j, "fraction", p.fraction) && read(j, "steps_per_second", p.steps_per_second) &&
             read(j, "eta_seconds", p.eta_seconds);
        if (const auto st = j.find("stage"); ok && st != j.end()) {
            ok = st->is_object();
            StageProgress s;
            if (ok) {
                ok = read(*st, "index", s.index) && read(*st, "kind", s.kind) &&
                     read(*st, "name", s.name);
                for (const auto& [key, value] : st->items())
                    if (key != "index" && key != "kind" && key != "name") {
                        ok = ok && value.is_number() && s.quantity.empty();
                        s.quantity = key;
                        if (value.is_number())
                            s.value = value.get<double>();
                    }
            }
            p.stage = s;
        }
        return ok ? std::optional<Event>(p) : std::nullopt;
    }
    if (name == "checkpoint") {
        CheckpointEvent c;
        return read(j, "step", c.step) ? std::optional<Event>(c) : std::nullopt;
    }
    if (name == "end") {
        EndEvent end;
        if (const auto s = j.find("summary"); s != j.end())
            end.summary = *s;
        return end;
    }
    if (name == "error") {
        ErrorEvent err;
        if (!read(j, "code", err.code) || !read(j, "message", err.message))
            return std::nullopt;
        for (const auto& [key, value] : j.items())
            if (key != "event" && key != "code" && key != "message")
                err.details[key] = value;
        return err;
    }
    return std::nullopt;
}

} // namespace dem::proto::worker
