#include "server/worker/checkpoint.hpp"

#include "engine/state_io.hpp"

#include <nlohmann/json.hpp>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <stdexcept>

#include <fcntl.h>
#include <unistd.h>

namespace dem::server {

namespace {

using nlohmann::json;

// "DEMPCKT" and the format's digit, as a little-endian 64-bit word.
constexpr std::uint64_t magic_of(int format) {
    return 0x00544b43504d4544ULL | (static_cast<std::uint64_t>('0' + format) << 56);
}
constexpr std::uint64_t magic = magic_of(checkpoint_format);

void fsync_file(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY);
    if (fd >= 0) {
        ::fsync(fd);
        ::close(fd);
    }
}

// The stored spec is the job's: the same text, or the same spec once this version has read it
// (a field added since, with its default, changes the text only).
bool same_spec(const std::string& stored, const proto::JobSpec& spec,
               const std::string& spec_text) {
    if (stored == spec_text)
        return true;
    try {
        proto::SpecLimits any;
        any.max_spheres = std::numeric_limits<std::size_t>::max();
        any.max_steps = std::numeric_limits<std::int64_t>::max();
        any.max_text_bytes = std::numeric_limits<std::size_t>::max();
        return proto::parse_job_spec_text(stored, any) == spec;
    } catch (const std::exception&) {
        return false;
    }
}

} // namespace

void write_checkpoint(const std::string& path, const CheckpointContent& c,
                      const engine::Simulation& sim) {
    using namespace engine::state_io;
    const std::string tmp = path + ".tmp";
    {
        std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
        put(f, magic);
        put_string(f, c.spec_text);
        put_string(f, c.provenance_text);
        put(f, c.wall_seconds);
        put_vec(f, c.series.step);
        c.series.for_each_column([&](const std::vector<double>& v) { put_vec(f, v); });
        save_stages(f, c.stages, c.current);
        sim.save_state(f); // with the loads of the moment (a tilt turns gravity)
        put(f, magic);
        f.flush();
        if (!f) {
            const int e = errno;
            std::error_code ignored;
            std::filesystem::remove(tmp, ignored);
            throw std::runtime_error("cannot write checkpoint " + tmp + ": " +
                                     (e != 0 ? std::strerror(e) : "write failed"));
        }
    }
    fsync_file(tmp);
    std::filesystem::rename(tmp, path);
}

CheckpointRead read_checkpoint(const std::string& path, const proto::JobSpec& spec,
                               const std::string& spec_text, const std::string& input_sha256,
                               engine::Simulation& sim, Series& series,
                               std::vector<StageRecord>& stages) {
    using namespace engine::state_io;
    std::ifstream f(path, std::ios::binary);
    if (!f)
        throw std::runtime_error("cannot read checkpoint " + path);
    std::uint64_t m = 0;
    get(f, m);
    if (m != magic) {
        for (int older = 3; older < checkpoint_format; ++older)
            if (m == magic_of(older))
                return {std::nullopt, "checkpoint " + path + " is of format " +
                                          std::to_string(older) + ", which this worker (format " +
                                          std::to_string(checkpoint_format) +
                                          ") does not read: the job restarts from step 0"};
        throw std::runtime_error(path + " is not a dem-worker checkpoint");
    }
    if (!same_spec(get_string(f), spec, spec_text))
        throw std::invalid_argument("checkpoint " + path + " belongs to another spec");
    Resumed r;
    const json provenance = json::parse(get_string(f), nullptr, false);
    if (!provenance.is_object() || !provenance.value("created_at", json()).is_string() ||
        !provenance.value("input_sha256", json()).is_string())
        throw std::runtime_error("checkpoint corrupt (provenance)");
    if (provenance["input_sha256"] != input_sha256)
        throw std::invalid_argument("checkpoint " + path +
                                    " belongs to another input: its packing had sha256 " +
                                    provenance["input_sha256"].get<std::string>() +
                                    ", the one read now has " + input_sha256);
    r.created_at = provenance["created_at"].get<std::string>();
    get(f, r.wall_seconds);
    get_vec(f, series.step);
    series.for_each_column([&](std::vector<double>& v) {
        get_vec(f, v);
        if (v.size() != series.step.size())
            throw std::runtime_error("checkpoint series corrupt");
    });
    r.stage = load_stages(f, stages);
    sim.restore_state(f);
    std::uint64_t end = 0;
    get(f, end);
    if (end != magic)
        throw std::runtime_error("checkpoint corrupt (end marker)");
    return {r, {}};
}

} // namespace dem::server
