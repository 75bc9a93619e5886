#include "client/commands.hpp"

#include "client/exit_codes.hpp"
#include "client/format.hpp"
#include "client/sweep_args.hpp"
#include "proto/codec.hpp"
#include "proto/job_spec.hpp"

#include <nlohmann/json.hpp>

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <iostream>
#include <sstream>
#include <vector>

namespace dem::client {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string one_id(const Session& s) {
    if (s.options.args.size() != 1)
        throw UsageError(s.options.command + " takes one " +
                         (s.options.command.rfind("sweep", 0) == 0 ? "sweep" : "job") + " id");
    return s.options.args[0];
}

void out(const json& j) {
    std::cout << j.dump() << std::endl;
}

int simple(Session& s, const std::string& method, const json& params) {
    const json r = s.rpc.call(method, params);
    if (s.options.json_output)
        out(r);
    else
        std::cout << (r.is_string() ? r.get<std::string>() : r.dump(2)) << "\n";
    return exit_ok;
}

// A call that may be retried once after a lost connection (it carries an idempotency key).
json call_retrying(Session& s, const std::string& method, const json& params) {
    try {
        return s.rpc.call(method, params);
    } catch (const ConnectionError&) {
        s.rpc.connect(); // once more, with the same key: the same answer comes back
        return s.rpc.call(method, params);
    }
}

// Reads the spec (a file, or '-' for stdin) and uploads its packing file, named by
// --packing (relative to here) or by packing.path (relative to the spec); the spec then
// names the upload. Returns an exit code (exit_ok: spec is ready).
int load_spec(Session& s, const std::string& spec_path, const std::string& packing_file,
              json& spec) {
    try {
        std::string text;
        if (spec_path == "-") {
            std::ostringstream piped;
            piped << std::cin.rdbuf();
            text = piped.str();
        } else {
            text = read_file(spec_path);
        }
        spec = dem::proto::parse_json_strict(text);
    } catch (const dem::proto::SpecError& e) {
        std::cerr << "dem-client: " << spec_path << ": " << e.what() << "\n";
        return exit_bad_spec;
    }
    if (!spec.is_object()) {
        std::cerr << "dem-client: " << spec_path << ": the spec must be a JSON object\n";
        return exit_bad_spec;
    }
    std::string upload;
    if (!packing_file.empty())
        upload = packing_file;
    else if (spec.contains("packing") && spec["packing"].is_object() &&
             spec["packing"].contains("path") && spec["packing"]["path"].is_string()) {
        const fs::path p = spec["packing"]["path"].get<std::string>();
        const fs::path base = spec_path == "-" ? fs::path(".") : fs::path(spec_path).parent_path();
        upload = (p.is_absolute() ? p : base / p).string();
    }
    if (upload.empty())
        return exit_ok;
    std::string text;
    try {
        text = read_file(upload);
    } catch (const std::exception& e) {
        std::cerr << "dem-client: packing: " << e.what() << "\n";
        return exit_bad_spec;
    }
    // The file's name names it in the server's errors and in the results' provenance; its
    // layout (packing.columns) goes with it, for the upload's checks and for the spec.
    json upload_params = {{"text", text}, {"name", fs::path(upload).filename().string()}};
    json columns;
    if (spec.contains("packing") && spec["packing"].is_object() &&
        spec["packing"].contains("columns"))
        columns = spec["packing"]["columns"];
    if (!columns.is_null())
        upload_params["columns"] = columns;
    const json in = s.rpc.call("input.upload", upload_params);
    if (!s.options.json_output)
        std::cerr << "uploaded " << upload << ": " << str(in, "spheres") << " spheres, "
                  << human_bytes(num(in, "size", 0)) << " -> " << str(in, "id") << "\n";
    spec["packing"] = {{"input", in.at("id")}};
    if (!columns.is_null())
        spec["packing"]["columns"] = columns;
    return exit_ok;
}

int watch(Session& s, const std::string& id, bool show) {
    const bool tty = ::isatty(2) != 0;
    auto last_print = std::chrono::steady_clock::now() - std::chrono::hours(1);
    bool drew = false;
    auto show_job = [&](const json& job, bool final) {
        if (!show)
            return;
        if (s.options.json_output) {
            out(job);
            return;
        }
        const auto now = std::chrono::steady_clock::now();
        if (tty) {
            std::cerr << "\r" << progress_line(job) << "\x1b[K" << (final ? "\n" : "")
                      << std::flush;
            drew = !final;
        } else if (final || now - last_print > std::chrono::seconds(2)) {
            std::cerr << progress_line(job) << "\n";
            last_print = now;
        }
    };
    json job;
    for (int attempt = 0;; ++attempt) {
        try {
            job = s.rpc.call("job.watch", {{"id", id}}, [&](const json& n) {
                if (n.contains("params") && n["params"].contains("job"))
                    show_job(n["params"]["job"], false);
            });
            break;
        } catch (const ConnectionError&) {
            // demd restarted (it keeps the job): reconnect a few times.
            if (attempt >= 5)
                throw;
            if (drew)
                std::cerr << "\n";
            std::cerr << "dem-client: connection lost, reconnecting...\n";
            ::sleep(static_cast<unsigned>(1 + attempt));
            try {
                s.rpc.connect();
            } catch (const ConnectionError&) {
            }
        }
    }
    const std::string state = str(job, "state");
    if (job.value("deleted", false)) {
        if (s.options.json_output)
            out(job);
        std::cerr << "dem-client: job " << id << " was deleted before it ran\n";
        return exit_not_found;
    }
    if (show) {
        show_job(job, true);
    } else if (s.options.json_output) {
        out(job);
    }
    if (!s.options.json_output) {
        if (job.contains("error") && job["error"].is_object())
            std::cerr << "job " << id << " " << state << ": " << str(job["error"], "code") << ": "
                      << str(job["error"], "message") << "\n";
        else if (!show)
            std::cout << id << " " << state << "\n";
    }
    return exit_for_state(state);
}

// A listing's options, as the method's params: --limit N an integer, each of text (--state S,
// --cursor C, ...) the value as given.
json page_params(const Session& s, std::initializer_list<std::string_view> text) {
    json params = json::object();
    const std::vector<std::string>& args = s.options.args;
    for (std::size_t k = 0; k < args.size(); ++k) {
        const std::string& a = args[k];
        if (k + 1 >= args.size())
            throw UsageError(s.options.command + ": " + a + " needs a value");
        if (std::find(text.begin(), text.end(), a) != text.end())
            params[a.substr(2)] = args[++k];
        else if (a == "--limit")
            params["limit"] = integer_option(a, args[++k]);
        else
            throw UsageError(s.options.command + ": unknown option '" + a + "'");
    }
    return params;
}

// After a page: "more: --cursor C" when there is a next one.
void print_next_cursor(const json& page) {
    if (page.contains("next_cursor") && page["next_cursor"].is_string())
        std::cout << "more: --cursor " << page["next_cursor"].get<std::string>() << "\n";
}

int by_id(Session& s, const char* method) {
    const json r = s.rpc.call(method, {{"id", one_id(s)}});
    if (s.options.json_output)
        out(r);
    else
        std::cout << str(r, "id") << " " << (r.contains("deleted") ? "deleted" : str(r, "state"))
                  << "\n";
    return exit_ok;
}

std::optional<json> fetch_one(Session& s, const std::string& id, const std::string& name,
                              const std::string& dir) {
    const fs::path target = fs::path(dir) / name;
    const fs::path part = target.string() + ".part";
    for (int attempt = 0; attempt < 2; ++attempt) {
        std::ofstream f(part, std::ios::binary | std::ios::trunc);
        if (!f)
            throw std::runtime_error("cannot write '" + part.string() + "'");
        dem::proto::Sha256 h;
        std::uint64_t offset = 0, size = 0;
        std::string sha;
        bool changed = false;
        for (;;) {
            const json r = s.rpc.call(
                "job.fetch", {{"id", id}, {"file", name}, {"offset", offset}, {"length", 4 << 20}});
            const std::string chunk_sha = r.at("sha256").get<std::string>();
            if (sha.empty()) {
                sha = chunk_sha;
                size = r.at("size").get<std::uint64_t>();
            } else if (chunk_sha != sha) {
                changed = true; // the file changed on the server: start again
                break;
            }
            const auto data = dem::proto::base64_decode(r.at("data").get<std::string>());
            if (!data)
                throw std::runtime_error("demd sent bad base64 for " + name);
            f.write(data->data(), static_cast<std::streamsize>(data->size()));
            h.update(*data);
            offset += data->size();
            if (r.at("eof").get<bool>() || data->empty())
                break;
        }
        f.close();
        if (changed)
            continue;
        const std::string got = h.hex();
        if (got != sha || offset != size) {
            fs::remove(part);
            std::cerr << "dem-client: " << name << ": checksum mismatch (got " << got
                      << ", demd says " << sha << ")\n";
            return std::nullopt;
        }
        fs::rename(part, target);
        if (!s.options.json_output)
            std::cout << target.string() << "  " << size << " bytes  sha256 " << sha << "  ok\n";
        return json{{"name", name}, {"path", target.string()}, {"size", size}, {"sha256", sha}};
    }
    fs::remove(part);
    std::cerr << "dem-client: " << name << " kept changing while it was downloaded\n";
    return std::nullopt;
}

int submit(Session& s) {
    std::string spec_path, packing_file, key;
    std::int64_t priority = 0;
    bool wait = false;
    for (std::size_t k = 0; k < s.options.args.size(); ++k) {
        const std::string& a = s.options.args[k];
        auto value = [&] {
            if (k + 1 >= s.options.args.size())
                throw UsageError(a + " needs a value");
            return s.options.args[++k];
        };
        if (a == "--packing")
            packing_file = value();
        else if (a == "--priority")
            priority = integer_option(a, value());
        else if (a == "--idempotency-key")
            key = value();
        else if (a == "--wait")
            wait = true;
        else if (!a.empty() && a[0] == '-' && a != "-")
            throw UsageError("submit: unknown option '" + a + "'");
        else if (spec_path.empty())
            spec_path = a;
        else
            throw UsageError("submit takes one spec file");
    }
    if (spec_path.empty())
        throw UsageError("submit needs a spec file (JSON; '-' for stdin)");
    json spec;
    if (const int code = load_spec(s, spec_path, packing_file, spec); code != exit_ok)
        return code;
    // Check locally first: the same reader as the server's, so errors come early.
    try {
        dem::proto::parse_job_spec(spec);
    } catch (const dem::proto::SpecError& e) {
        std::cerr << "dem-client: " << spec_path << ": " << e.what() << "\n";
        return exit_bad_spec;
    } catch (const dem::proto::PackingError& e) {
        std::cerr << "dem-client: " << spec_path << ": packing: " << e.what() << "\n";
        return exit_bad_spec;
    }
    if (key.empty())
        key = dem::proto::random_hex(16); // so that a retry after a lost connection is harmless
    const json params = {{"spec", spec}, {"priority", priority}, {"idempotency_key", key}};
    const json job = call_retrying(s, "job.submit", params);
    if (s.options.json_output)
        out(job);
    else
        std::cout << str(job, "id") << std::endl;
    if (wait)
        return watch(s, job.at("id").get<std::string>(), true);
    return exit_ok;
}

int status(Session& s) {
    const json job = s.rpc.call("job.status", {{"id", one_id(s)}});
    if (s.options.json_output)
        out(job);
    else
        print_job(job);
    return exit_ok;
}

int list(Session& s) {
    const json r = s.rpc.call(
        "job.list", page_params(s, {"--state", "--name", "--sweep", "--since", "--cursor"}));
    if (s.options.json_output) {
        out(r);
        return exit_ok;
    }
    std::printf("%-16s  %-24s  %-9s  %4s  %-24s  %s\n", "ID", "NAME", "STATE", "PRIO", "SUBMITTED",
                "PROGRESS");
    for (const json& j : r.at("jobs")) {
        std::string prog = "-";
        if (j.contains("progress") && j["progress"].is_object())
            prog = std::to_string(
                       static_cast<int>(std::lround(100 * num(j["progress"], "fraction", 0)))) +
                   "% step " + str(j["progress"], "step");
        std::printf("%-16s  %-24s  %-9s  %4s  %-24s  %s\n", str(j, "id").c_str(),
                    str(j, "name").substr(0, 24).c_str(), str(j, "state").c_str(),
                    str(j, "priority").c_str(), str(j, "submitted_at").c_str(), prog.c_str());
    }
    print_next_cursor(r);
    return exit_ok;
}

int cancel(Session& s) {
    const json job = s.rpc.call("job.cancel", {{"id", one_id(s)}});
    if (s.options.json_output)
        out(job);
    else
        std::cout << str(job, "id") << " " << str(job, "state") << "\n";
    return exit_ok;
}

int files(Session& s) {
    const json r = s.rpc.call("job.files", {{"id", one_id(s)}});
    if (s.options.json_output) {
        out(r);
        return exit_ok;
    }
    for (const json& f : r.at("files"))
        std::printf("%-14s %12s  %s  %s\n", str(f, "name").c_str(),
                    std::to_string(f.value("size", 0LL)).c_str(), str(f, "sha256").c_str(),
                    str(f, "modified_at").c_str());
    return exit_ok;
}

int fetch(Session& s) {
    std::string id, dir = ".";
    std::vector<std::string> names;
    for (std::size_t k = 0; k < s.options.args.size(); ++k) {
        const std::string& a = s.options.args[k];
        if (a == "-o" || a == "--output") {
            if (k + 1 >= s.options.args.size())
                throw UsageError("fetch: -o needs a folder");
            dir = s.options.args[++k];
        } else if (id.empty()) {
            id = a;
        } else {
            names.push_back(a);
        }
    }
    if (id.empty())
        throw UsageError("fetch needs a job id");
    if (names.empty()) {
        // Keep the answer: a range-for over a member of a temporary reads freed memory.
        const json listing = s.rpc.call("job.files", {{"id", id}});
        for (const json& f : listing.at("files"))
            names.push_back(f.at("name").get<std::string>());
    }
    fs::create_directories(dir);
    json report = json::array();
    for (const std::string& name : names) {
        const auto r = fetch_one(s, id, name, dir);
        if (!r)
            return exit_checksum;
        report.push_back(*r);
    }
    if (s.options.json_output)
        out({{"id", id}, {"files", report}});
    return exit_ok;
}

int sweep(Session& s) {
    std::string spec_path, name;
    std::int64_t priority = 0;
    bool wait = false, zip = false;
    json parameters = json::object();
    for (std::size_t k = 0; k < s.options.args.size(); ++k) {
        const std::string& a = s.options.args[k];
        auto value = [&] {
            if (k + 1 >= s.options.args.size())
                throw UsageError(a + " needs a value");
            return s.options.args[++k];
        };
        if (a == "--set") {
            try {
                auto [path, values] = parse_set_option(value());
                if (parameters.contains(path))
                    throw UsageError("--set " + path + " is given twice");
                parameters[path] = std::move(values);
            } catch (const SetOptionError& e) {
                throw UsageError(e.what());
            }
        } else if (a == "--zip") {
            zip = true;
        } else if (a == "--name") {
            name = value();
        } else if (a == "--priority") {
            priority = integer_option(a, value());
        } else if (a == "--wait") {
            wait = true;
        } else if (!a.empty() && a[0] == '-' && a != "-") {
            throw UsageError("sweep: unknown option '" + a + "'");
        } else if (spec_path.empty()) {
            spec_path = a;
        } else {
            throw UsageError("sweep takes one spec file");
        }
    }
    if (spec_path.empty())
        throw UsageError("sweep needs a spec file (JSON; '-' for stdin)");
    if (parameters.empty())
        throw UsageError("sweep needs at least one --set PATH=V1,V2,...");
    json spec;
    if (const int code = load_spec(s, spec_path, "", spec); code != exit_ok)
        return code;
    json params = {{"spec", spec},
                   {"parameters", parameters},
                   {"mode", zip ? "zip" : "product"},
                   {"priority", priority},
                   {"idempotency_key", dem::proto::random_hex(16)}};
    if (!name.empty())
        params["name"] = name;
    const json sw = call_retrying(s, "sweep.submit", params);
    if (s.options.json_output)
        out(sw);
    else
        std::cout << str(sw, "id") << "  " << sw.at("jobs").size() << " jobs" << std::endl;
    if (!wait)
        return exit_ok;
    // Each job in turn: the sweep has ended when the last one has.
    std::string worst = "succeeded";
    for (const json& j : sw.at("jobs")) {
        const int code = watch(s, j.at("id").get<std::string>(), false);
        if (code == exit_job_failed)
            worst = "failed";
        else if (code == exit_job_cancelled && worst == "succeeded")
            worst = "cancelled";
    }
    return exit_for_state(worst);
}

int sweep_status(Session& s) {
    const json sw = s.rpc.call("sweep.status", {{"id", one_id(s)}});
    if (s.options.json_output) {
        out(sw);
        return exit_ok;
    }
    std::cout << "id            " << str(sw, "id") << "\n"
              << "name          " << str(sw, "name") << "\n"
              << "state         " << str(sw, "state") << "\n"
              << "mode          " << str(sw, "mode") << "\n"
              << "created       " << str(sw, "created_at") << "\n"
              << "jobs          " << str(sw, "size") << " " << sw.value("counts", json()).dump()
              << "\n";
    for (const json& j : sw.at("jobs")) {
        std::string params;
        const json point = j.value("parameters", json::object()); // kept: items() is a view
        for (const auto& [path, v] : point.items())
            params += (params.empty() ? "" : " ") + path + "=" + v.dump();
        const json h = j.value("headline", json::object());
        std::printf("%-16s  %-9s  %-40s  steps %s  %s\n", str(j, "id").c_str(),
                    str(j, "state").c_str(), params.c_str(), str(h, "steps").c_str(),
                    str(h, "stop_reason").c_str());
    }
    return exit_ok;
}

int sweep_table(Session& s) {
    std::string id, file;
    for (std::size_t k = 0; k < s.options.args.size(); ++k) {
        const std::string& a = s.options.args[k];
        if (a == "-o" || a == "--output") {
            if (k + 1 >= s.options.args.size())
                throw UsageError("sweep-table: -o needs a file");
            file = s.options.args[++k];
        } else if (id.empty()) {
            id = a;
        } else {
            throw UsageError("sweep-table takes one sweep id");
        }
    }
    if (id.empty())
        throw UsageError("sweep-table needs a sweep id");
    const json r = s.rpc.call("sweep.table", {{"id", id}});
    const std::string csv = r.at("csv").get<std::string>();
    if (file.empty()) {
        std::cout << csv << std::flush;
        return exit_ok;
    }
    const fs::path part = file + ".part";
    {
        std::ofstream f(part, std::ios::binary | std::ios::trunc);
        f << csv;
        if (!f.flush())
            throw std::runtime_error("cannot write '" + part.string() + "'");
    }
    fs::rename(part, file);
    if (!s.options.json_output)
        std::cerr << file << "  " << csv.size() << " bytes\n";
    return exit_ok;
}

int sweep_list(Session& s) {
    const json r = s.rpc.call("sweep.list", page_params(s, {"--cursor"}));
    if (s.options.json_output) {
        out(r);
        return exit_ok;
    }
    std::printf("%-20s  %-24s  %-9s  %5s  %s\n", "ID", "NAME", "STATE", "JOBS", "CREATED");
    for (const json& sw : r.at("sweeps"))
        std::printf("%-20s  %-24s  %-9s  %5s  %s\n", str(sw, "id").c_str(),
                    str(sw, "name").substr(0, 24).c_str(), str(sw, "state").c_str(),
                    str(sw, "size").c_str(), str(sw, "created_at").c_str());
    print_next_cursor(r);
    return exit_ok;
}

// In the order of docs/service.md's list, which tests/unit/test_client_commands.cpp holds it to.
constexpr Command table[] = {
    {"submit", "SPEC [--packing FILE] [--priority N] [--idempotency-key K] [--wait]",
     "submit a job spec (JSON); a packing {\"path\": F} (relative to the spec) or --packing FILE "
     "is uploaded first; prints the job id",
     submit},
    {"status", "ID", "the job's state and progress", status},
    {"list", "[--state S] [--name PREFIX] [--sweep ID] [--since TIME] [--limit N] [--cursor C]",
     "jobs, newest first; a page of --limit (default 100), the next one with --cursor (printed "
     "after the page)",
     list},
    {"delete", "ID", "delete an ended or queued job, its record and files",
     [](Session& s) { return by_id(s, "job.delete"); }},
    {"watch", "ID", "follow the job's progress until it ends",
     [](Session& s) { return watch(s, one_id(s), true); }},
    {"wait", "ID", "wait until the job ends (quietly)",
     [](Session& s) { return watch(s, one_id(s), false); }},
    {"cancel", "ID", "cancel a queued or running job", cancel},
    {"files", "ID", "the job's result files (name, size, sha256)", files},
    {"fetch", "ID [FILE...] [-o DIR]", "download files (default: all) and check their sha256",
     fetch},
    {"sweep", "SPEC --set PATH=V1,V2,... [--set ...] [--zip] [--name N] [--priority N] [--wait]",
     "one job per point of the parameters (dotted paths into the spec: model.kn, "
     "material.youngs_modulus, model.gravity.0), their Cartesian product or, with --zip, the "
     "lists paired; prints its id",
     sweep},
    {"sweep-status", "ID", "the sweep's state and its jobs' headline numbers", sweep_status},
    {"sweep-table", "ID [-o FILE]", "table.csv: one row a job", sweep_table},
    {"sweep-list", "[--limit N] [--cursor C]",
     "sweeps, newest first; the next page with --cursor (printed after the page)", sweep_list},
    {"sweep-cancel", "ID", "cancel the sweep's queued jobs and stop its running ones",
     [](Session& s) { return by_id(s, "sweep.cancel"); }},
    {"sweep-delete", "ID", "delete the sweep and its jobs (refused while one of them runs)",
     [](Session& s) { return by_id(s, "sweep.delete"); }},
    {"ping", "", "check that demd answers",
     [](Session& s) { return simple(s, "ping", json::object()); }},
    {"version", "", "demd's version, API level and methods",
     [](Session& s) { return simple(s, "version", json::object()); }},
};

// A row of --help: "  name synopsis", then the summary from column 26 (on the next line when
// the name and synopsis reach it), wrapped at 92 columns.
std::string help_row(const Command& c) {
    constexpr std::size_t column = 26, width = 92;
    std::string row = "  " + std::string(c.name);
    if (!c.synopsis.empty())
        row += " " + std::string(c.synopsis);
    if (row.size() + 2 > column)
        row += "\n" + std::string(column, ' ');
    else
        row.resize(column, ' ');
    std::size_t used = column;
    std::istringstream words{std::string(c.summary)};
    bool first = true;
    for (std::string word; words >> word; first = false) {
        if (!first && used + 1 + word.size() > width) {
            row += "\n" + std::string(column, ' ');
            used = column;
        } else if (!first) {
            row += ' ';
            ++used;
        }
        row += word;
        used += word.size();
    }
    return row + "\n";
}

} // namespace

std::span<const Command> commands() {
    return table;
}

const Command* find_command(std::string_view name) {
    for (const Command& c : table)
        if (c.name == name)
            return &c;
    return nullptr;
}

std::string usage_text() {
    std::string u = "usage: dem-client [--server HOST:PORT] [--json] COMMAND [ARGS]\n\n";
    for (const Command& c : table)
        u += help_row(c);
    return u + R"(
Options: --server HOST:PORT (default $DEM_SERVER, else 127.0.0.1:8740), --json (machine-
readable output on stdout, one JSON document per line), --token-file F (default: $DEM_TOKEN).
Exit status: 0 ok (for watch, wait, submit --wait: the job succeeded; sweep --wait: all its
jobs did), 1 error, 2 bad spec, 3 job failed, 4 job cancelled, 5 not found (or deleted),
6 connection error, 7 unauthorized, 8 refused (limit, conflict, shutting down), 9 checksum
mismatch, 64 usage.
)";
}

} // namespace dem::client
