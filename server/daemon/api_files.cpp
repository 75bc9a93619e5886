// The API's file methods: input.upload, job.files, job.fetch, and the opening of a job file for
// an HTTP download.
#include "server/daemon/api.hpp"

#include "proto/packing_text.hpp"
#include "server/daemon/api_internal.hpp"
#include "server/daemon/util.hpp"

#include <boost/asio/post.hpp>

#include <filesystem>

namespace dem::server::daemon {

namespace fs = std::filesystem;

namespace {

constexpr std::uint64_t default_chunk = 1u << 20;
constexpr std::uint64_t max_chunk = 8u << 20;

} // namespace

void Api::upload(const Params& p, Reply reply) {
    const json* t = p.get("text");
    if (t == nullptr || !t->is_string())
        throw ApiError(ErrorCode::invalid_params,
                       "text: expected the packing text (a string: x y z [d] per line)",
                       {{"field", "text"}});
    // The file's name (for messages) and its layout (packing.columns), both optional.
    std::string name;
    if (const json* n = p.get("name"); n != nullptr && !n->is_null()) {
        if (!n->is_string() || n->get_ref<const std::string&>().empty() ||
            n->get_ref<const std::string&>().size() > 255 ||
            std::any_of(n->get_ref<const std::string&>().begin(),
                        n->get_ref<const std::string&>().end(),
                        [](char c) { return static_cast<unsigned char>(c) < 0x20; }))
            throw ApiError(ErrorCode::invalid_params,
                           "name: expected the file's name (1 to 255 bytes, no control characters)",
                           {{"field", "name"}});
        name = n->get<std::string>();
    }
    proto::ColumnLayout layout;
    if (const json* c = p.get("columns"); c != nullptr && !c->is_null()) {
        std::vector<std::string> names;
        bool strings = c->is_array();
        for (std::size_t i = 0; strings && i < c->size(); ++i) {
            strings = (*c)[i].is_string();
            if (strings)
                names.push_back((*c)[i].get<std::string>());
        }
        try {
            if (!strings)
                throw std::invalid_argument("expected an array of column names");
            layout = proto::parse_column_layout(names);
        } catch (const std::invalid_argument& e) {
            throw ApiError(ErrorCode::invalid_params, std::string("columns: ") + e.what(),
                           {{"field", "columns"}});
        }
    }
    on_pool(reply, [this, text = std::make_shared<const std::string>(t->get<std::string>()), name,
                    layout](Reply r) {
        const proto::PackingLimits limits{config_.max_spheres};
        proto::PackingData data;
        try {
            data = proto::parse_packing_text(*text, limits, layout);
            const double length_unit = proto::resolve_length_unit(std::nullopt, data);
            proto::validate_packing(data, proto::min_separation_per_length_unit * length_unit,
                                    limits);
        } catch (const proto::PackingError& e) {
            throw packing_error(e, "text", name);
        }
        InputRecord rec;
        rec.sha256 = sha256_hex(*text);
        rec.id = "in-" + rec.sha256.substr(0, 32);
        rec.size = static_cast<std::int64_t>(text->size());
        rec.spheres = static_cast<std::int64_t>(data.positions.size());
        rec.created_at = now_ms();
        if (!name.empty())
            rec.name = name;
        const std::string path = service_.input_path(rec.id);
        std::error_code ec;
        if (!fs::exists(path, ec)) {
            try {
                write_file_atomically(path, *text);
            } catch (const std::exception& e) {
                throw storage_error("cannot store the input", e);
            }
        }
        boost::asio::post(service_.strand(), [this, rec, r, text, path] {
            guarded(r, [&] {
                try {
                    // An orphan removed between the check above and now: written again.
                    std::error_code missing;
                    if (!fs::exists(path, missing))
                        write_file_atomically(path, *text);
                    r(Outcome::ok(service_.add_input(rec), 201));
                } catch (const SqliteError& e) {
                    throw storage_error("cannot store the input", e);
                } catch (const std::system_error& e) {
                    throw storage_error("cannot store the input", e);
                }
            });
        });
    });
}

void Api::files(const Params& p, Reply reply) {
    const std::string id = p.job_id();
    boost::asio::post(service_.strand(), [this, id, reply] {
        guarded(reply, [&] {
            const auto [dir, st] = service_.job_dir_and_state(id);
            files_.post([this, id, dir = dir, st = st, reply] {
                guarded(reply, [&] {
                    json list = json::array();
                    for (const auto name : job_file_names) {
                        if (const auto f = files_.info(dir, name))
                            list.push_back({{"name", f->name},
                                            {"size", f->size},
                                            {"modified_at", format_rfc3339(f->modified_ms)},
                                            {"sha256", f->sha256}});
                    }
                    reply(Outcome::ok({{"id", id}, {"state", st}, {"files", list}}));
                });
            });
        });
    });
}

namespace {
std::string job_file_list() {
    std::string names;
    for (const auto n : job_file_names)
        names += std::string(names.empty() ? "" : ", ") + std::string(n);
    return names;
}
} // namespace

void Api::fetch(const Params& p, Reply reply) {
    const std::string file = p.string("file", 256);
    if (!is_job_file(file))
        throw ApiError(ErrorCode::bad_file,
                       "file: " + quoted(file) + " is not a job file (one of " + job_file_list() +
                           ")",
                       {{"field", "file"}, {"file", file}});
    const std::string id = p.job_id();
    const auto offset = static_cast<std::uint64_t>(
        p.integer("offset", 0, 0, std::numeric_limits<std::int64_t>::max()));
    const auto length = static_cast<std::uint64_t>(
        p.integer("length", default_chunk, 1, static_cast<std::int64_t>(max_chunk)));
    boost::asio::post(service_.strand(), [this, id, file, offset, length, reply] {
        guarded(reply, [&] {
            const auto [dir, st] = service_.job_dir_and_state(id);
            files_.post([this, id, file, offset, length, dir = dir, st = st, reply] {
                guarded(reply, [&] {
                    const auto f = files_.open(dir + "/" + file);
                    if (!f)
                        throw ApiError(ErrorCode::not_found,
                                       "job " + id + " has no " + file +
                                           (is_terminal(st) ? "" : " yet (it is " + st + ")"),
                                       {{"id", id}, {"file", file}, {"state", st}});
                    if (offset > f->size)
                        throw ApiError(ErrorCode::invalid_params,
                                       "offset: " + std::to_string(offset) +
                                           " is beyond the end of " + file + " (" +
                                           std::to_string(f->size) + " bytes)",
                                       {{"field", "offset"}, {"size", f->size}});
                    const std::string data = files_.read(*f, offset, length);
                    reply(Outcome::ok({{"id", id},
                                       {"file", file},
                                       {"data", base64_encode(data)},
                                       {"offset", offset},
                                       {"length", data.size()},
                                       {"size", f->size},
                                       {"eof", offset + data.size() >= f->size},
                                       {"sha256", files_.sha256(*f)}}));
                });
            });
        });
    });
}

void Api::open_job_file(const std::string& id, const std::string& name, Opened done) {
    if (!is_job_file(name)) {
        done(ApiError(ErrorCode::bad_file,
                      quoted(name) + " is not a job file (one of " + job_file_list() + ")",
                      {{"file", name}}),
             std::nullopt);
        return;
    }
    if (!is_valid_id(id)) {
        done(ApiError(ErrorCode::not_found, "no job " + quoted(id), {{"id", id}}), std::nullopt);
        return;
    }
    boost::asio::post(service_.strand(), [this, id, name, done] {
        try {
            const auto [dir, st] = service_.job_dir_and_state(id);
            files_.post([this, id, name, dir = dir, st = st, done] {
                try {
                    auto f = files_.open(dir + "/" + name);
                    if (!f)
                        done(ApiError(ErrorCode::not_found,
                                      "job " + id + " has no " + name +
                                          (is_terminal(st) ? "" : " yet (it is " + st + ")"),
                                      {{"id", id}, {"file", name}, {"state", st}}),
                             std::nullopt);
                    else
                        done(std::nullopt, std::move(f));
                } catch (const std::exception& e) {
                    done(ApiError(ErrorCode::internal, e.what()), std::nullopt);
                }
            });
        } catch (const ApiError& e) {
            done(e, std::nullopt);
        } catch (const std::exception& e) {
            done(ApiError(ErrorCode::internal, e.what()), std::nullopt);
        }
    });
}

} // namespace dem::server::daemon
