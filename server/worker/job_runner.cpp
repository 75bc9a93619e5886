#include "server/worker/job_runner.hpp"

#include "engine/isa.hpp"
#include "engine/state_io.hpp"
#include "proto/series_text.hpp"
#include "server/h5/h5_file.hpp"
#include "server/worker/result_analysis.hpp"
#include "server/worker/stages.hpp"
#include "server/worker/vec3_rows.hpp"

#include <omp.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <stdexcept>

#include <fcntl.h>
#include <unistd.h>

#include "dem_build_version.hpp"

namespace dem::server {

const char* engine_version() {
    return DEM_GIT_DESCRIBE;
}

std::string format_rfc3339_utc(std::chrono::system_clock::time_point t) {
    using namespace std::chrono;
    const auto ms = floor<milliseconds>(t);
    const auto day = floor<days>(ms);
    const year_month_day ymd{day};
    const hh_mm_ss<milliseconds> hms{ms - day};
    char buf[40];
    std::snprintf(buf, sizeof buf, "%04d-%02u-%02uT%02lld:%02lld:%02lld.%03lldZ",
                  static_cast<int>(ymd.year()), static_cast<unsigned>(ymd.month()),
                  static_cast<unsigned>(ymd.day()), static_cast<long long>(hms.hours().count()),
                  static_cast<long long>(hms.minutes().count()),
                  static_cast<long long>(hms.seconds().count()),
                  static_cast<long long>(hms.subseconds().count()));
    return buf;
}

bool is_rfc3339_utc(std::string_view t) {
    std::size_t p = 0;
    auto number = [&](std::size_t n, int& v) {
        v = 0;
        for (std::size_t k = 0; k < n; ++k, ++p) {
            if (p >= t.size() || t[p] < '0' || t[p] > '9')
                return false;
            v = v * 10 + (t[p] - '0');
        }
        return true;
    };
    auto next = [&](char c) { return p < t.size() && t[p++] == c; };
    int y = 0, mo = 0, d = 0, h = 0, mi = 0, sec = 0;
    if (!number(4, y) || !next('-') || !number(2, mo) || !next('-') || !number(2, d) ||
        !next('T') || !number(2, h) || !next(':') || !number(2, mi) || !next(':') ||
        !number(2, sec))
        return false;
    const std::chrono::year_month_day date{std::chrono::year{y},
                                           std::chrono::month{static_cast<unsigned>(mo)},
                                           std::chrono::day{static_cast<unsigned>(d)}};
    if (!date.ok() || h > 23 || mi > 59 || sec > 60)
        return false;
    if (p < t.size() && t[p] == '.') {
        const std::size_t first = ++p;
        while (p < t.size() && t[p] >= '0' && t[p] <= '9')
            ++p;
        if (p == first || p - first > 9)
            return false;
    }
    return next('Z') && p == t.size();
}

namespace {

using engine::Vec3;
using nlohmann::json;

// The time series of result.h5's /series (docs/results.md), one entry per sample.
struct Series {
    std::vector<std::int64_t> step;
    std::vector<double> time, mean_height, mean_height_normalised, kinetic_energy,
        kinetic_energy_total, kinetic_translational, kinetic_rotational, max_velocity, max_force,
        mean_force, mean_displacement, max_overlap, wall_seconds;
    std::vector<std::int64_t> stage; // not in the checkpoint: stage_of_step gives it again

    void add(const engine::Sample& s, double overlap, std::int64_t stage_index) {
        step.push_back(s.step);
        stage.push_back(stage_index);
        time.push_back(s.time);
        mean_height.push_back(s.obs.mean_height);
        mean_height_normalised.push_back(s.mean_height_normalised);
        kinetic_energy.push_back(s.obs.kinetic_energy_per_sphere);
        kinetic_energy_total.push_back(s.obs.kinetic_energy);
        kinetic_translational.push_back(s.obs.kinetic_translational);
        kinetic_rotational.push_back(s.obs.kinetic_rotational);
        max_velocity.push_back(s.obs.max_velocity);
        max_force.push_back(s.obs.max_force);
        mean_force.push_back(s.obs.mean_force);
        mean_displacement.push_back(s.obs.mean_displacement);
        max_overlap.push_back(overlap);
        wall_seconds.push_back(s.wall_seconds);
    }

    // Sample i as a line of series.csv, in proto::series::columns order.
    proto::series::Row row(std::size_t i) const {
        return {static_cast<double>(step[i]),
                time[i],
                mean_height[i],
                mean_height_normalised[i],
                kinetic_energy[i],
                kinetic_energy_total[i],
                kinetic_translational[i],
                kinetic_rotational[i],
                max_velocity[i],
                max_force[i],
                mean_force[i],
                mean_displacement[i],
                max_overlap[i],
                wall_seconds[i],
                static_cast<double>(stage[i])};
    }

    // The doubles, for the checkpoint.
    template <class F>
    void for_each_column(F&& f) {
        f(time);
        f(mean_height);
        f(mean_height_normalised);
        f(kinetic_energy);
        f(kinetic_energy_total);
        f(kinetic_translational);
        f(kinetic_rotational);
        f(max_velocity);
        f(max_force);
        f(mean_force);
        f(mean_displacement);
        f(max_overlap);
        f(wall_seconds);
    }
};

// The stage a sample at `step` was taken in (proto::series::stage_of_step: the stages end in
// order, so the ended ones come first).
std::int64_t stage_of_step(const std::vector<StageRecord>& stages, std::int64_t step) {
    std::vector<std::int64_t> ended_at;
    for (const StageRecord& s : stages) {
        if (!s.ended)
            break;
        ended_at.push_back(s.end_step);
    }
    return proto::series::stage_of_step(ended_at, stages.size(), step);
}

// series.csv (proto/series_text.hpp): the samples so far, which demd reads for the live series
// of a running job. Written whole when the run starts (a resume's samples come from its
// checkpoint), then a sample a line, flushed at each progress report. A failed write ends the
// file (logged once), not the run: result.h5 holds the series.
class SeriesLog {
public:
    SeriesLog(const std::string& path, const Series& series,
              std::function<void(const std::string&)> say)
        : path_(path), say_(std::move(say)), file_(std::fopen(path.c_str(), "w")) {
        if (!file_) {
            fail();
            return;
        }
        put(proto::series::header_line());
        for (std::size_t i = 0; i < series.step.size(); ++i)
            put(proto::series::format_row(series.row(i)));
        flush();
    }
    ~SeriesLog() {
        if (file_)
            std::fclose(file_);
    }
    SeriesLog(const SeriesLog&) = delete;
    SeriesLog& operator=(const SeriesLog&) = delete;

    void append_last(const Series& series) {
        if (file_ && !series.step.empty())
            put(proto::series::format_row(series.row(series.step.size() - 1)));
    }
    void flush() {
        if (file_ && std::fflush(file_) != 0)
            fail();
    }

private:
    void put(const std::string& line) {
        if (std::fwrite(line.data(), 1, line.size(), file_) != line.size())
            fail();
    }
    void fail() {
        const int e = errno;
        say_(path_ + ": " + (e ? std::strerror(e) : "write failed") +
             "; the live series stops here (result.h5 will hold the whole series)");
        if (file_)
            std::fclose(file_);
        file_ = nullptr;
    }

    std::string path_;
    std::function<void(const std::string&)> say_;
    std::FILE* file_ = nullptr;
};

// checkpoint.bin: magic, the spec it belongs to, the run's provenance (JSON: created_at and
// input_sha256, so that a resume writes the same), the driver's state, the series so far, the
// protocol's stages and the simulation state (with its loads: gravity, walls, cell). A version 3
// checkpoint (before the provenance) is read too.
constexpr std::uint64_t checkpoint_magic = 0x34544b43504d4544ULL;    // "DEMPCKT4"
constexpr std::uint64_t checkpoint_magic_v3 = 0x33544b43504d4544ULL; // "DEMPCKT3"

void fsync_file(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY);
    if (fd >= 0) {
        ::fsync(fd);
        ::close(fd);
    }
}

void write_checkpoint(const std::string& path, const std::string& spec_text,
                      const std::string& provenance_text, const engine::Simulation& sim,
                      std::int64_t held, double wall_seconds, Series& series,
                      const std::vector<StageRecord>& stages, std::size_t current) {
    using namespace engine::state_io;
    const std::string tmp = path + ".tmp";
    {
        std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
        put(f, checkpoint_magic);
        put_string(f, spec_text);
        put_string(f, provenance_text);
        put(f, held);
        put(f, wall_seconds);
        put_vec(f, series.step);
        series.for_each_column([&](std::vector<double>& v) { put_vec(f, v); });
        save_stages(f, stages, current);
        sim.save_state(f); // with the loads of the moment (a tilt turns gravity)
        put(f, checkpoint_magic);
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

struct Resumed {
    std::int64_t held = 0;
    double wall_seconds = 0;
    std::size_t stage = 0;
    std::optional<std::string> created_at; // the run's, when the checkpoint has it
};

// Refuses (std::invalid_argument) a checkpoint of another spec, or of a packing whose bytes
// were not those read now (input_sha256).
Resumed read_checkpoint(const std::string& path, const std::string& spec_text,
                        const std::string& input_sha256, engine::Simulation& sim, Series& series,
                        std::vector<StageRecord>& stages) {
    using namespace engine::state_io;
    std::ifstream f(path, std::ios::binary);
    if (!f)
        throw std::runtime_error("cannot read checkpoint " + path);
    std::uint64_t magic = 0;
    get(f, magic);
    if (magic != checkpoint_magic && magic != checkpoint_magic_v3)
        throw std::runtime_error(path + " is not a dem-worker checkpoint");
    if (get_string(f) != spec_text)
        throw std::invalid_argument("checkpoint " + path + " belongs to another spec");
    Resumed r;
    if (magic == checkpoint_magic) {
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
    }
    get(f, r.held);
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
    return r;
}

// Remaining wall seconds: from the kinetic energy's recent exponential decay towards the
// threshold when there is one, else from the step cap.
double estimate_eta(const Series& s, const engine::RunControls& rc, double steps_per_second) {
    if (s.step.empty() || steps_per_second <= 0)
        return -1;
    const std::int64_t now = s.step.back();
    double remaining = static_cast<double>(rc.max_steps - now);
    if (rc.stop && rc.stop->kinetic_energy_per_sphere && s.step.size() >= 4) {
        const std::size_t last = s.step.size() - 1, back = last - last / 4;
        const double e1 = s.kinetic_energy[back], e2 = s.kinetic_energy[last];
        const double target = *rc.stop->kinetic_energy_per_sphere;
        if (e1 > 0 && e2 > 0 && e2 < e1 && s.step[last] > s.step[back]) {
            const double rate =
                std::log(e1 / e2) / static_cast<double>(s.step[last] - s.step[back]);
            const double needed = e2 > target ? std::log(e2 / target) / rate : 0.0;
            remaining = std::min(remaining, needed + static_cast<double>(rc.stop->check_every *
                                                                         rc.stop->consecutive));
        }
    }
    return std::max(0.0, remaining) / steps_per_second;
}

engine::RunControls controls_from(const proto::RunSpec& r, const std::atomic<bool>* cancel) {
    engine::RunControls rc;
    rc.max_steps = r.max_steps;
    rc.max_wall_seconds = r.max_wall_seconds;
    rc.sample_every = r.sample_every;
    rc.cancel = cancel;
    if (r.stop) {
        engine::StopCriteria c;
        c.kinetic_energy_per_sphere = r.stop->kinetic_energy_per_sphere;
        c.max_velocity = r.stop->max_velocity;
        c.max_force = r.stop->max_force;
        c.check_every = r.stop->check_every;
        c.consecutive = r.stop->consecutive;
        rc.stop = c;
    } else {
        rc.stop.reset();
    }
    return rc;
}

// This machine's name (gethostname), or nullopt when it has none.
std::optional<std::string> host_name() {
    char buf[256] = {};
    if (::gethostname(buf, sizeof buf - 1) != 0 || buf[0] == '\0')
        return std::nullopt;
    return std::string(buf);
}

json or_null(const std::optional<std::string>& s) {
    return s ? json(*s) : json(nullptr);
}

void write_json_atomically(const std::string& path, const json& j) {
    const std::string tmp = path + ".tmp";
    {
        std::ofstream f(tmp, std::ios::trunc);
        f << j.dump(2) << '\n';
        f.flush();
        if (!f)
            throw std::runtime_error("cannot write " + tmp);
    }
    std::filesystem::rename(tmp, path);
}

} // namespace

JobOutcome run_job(const proto::JobSpec& spec, PreparedJob job, const std::string& out_dir,
                   const RunOptions& options, const EventSink& on_event) {
    namespace fs = std::filesystem;
    fs::create_directories(out_dir);
    const std::string checkpoint_path =
        (fs::path(out_dir) / proto::worker::checkpoint_file).string();
    const bool resuming = options.resume && fs::exists(checkpoint_path);
    std::ofstream log(fs::path(out_dir) / "log.txt", resuming ? std::ios::app : std::ios::trunc);
    auto say = [&](const std::string& line) { log << line << '\n' << std::flush; };

    const std::size_t n = job.particles.n_owned;
    const double initial_mean_height =
        engine::measure(job.particles, job.config.gravity, {}).mean_height;
    engine::RunControls rc = controls_from(spec.run, options.cancel);
    rc.suspend = options.suspend;
    if (options.suspend_at_step)
        rc.suspend_at_step = *options.suspend_at_step;
    const std::string spec_text = proto::to_json(spec).dump();
    const std::vector<Vec3>& reference = job.initial_position; // by id, as the particles
    // Provenance (docs/results.md): created_at defaults to when this run began, and a resume
    // keeps the one its checkpoint has.
    const Provenance& given = options.provenance;
    std::string created_at = given.created_at.value_or(format_rfc3339_utc(given.started));
    const std::optional<std::string> input_name =
        given.input_name ? given.input_name : job.input_name;
    const std::optional<std::string> host = host_name();
    auto provenance_text = [&] {
        return json{{"created_at", created_at}, {"input_sha256", job.input_sha256}}.dump();
    };

    engine::Simulation sim(std::move(job.particles), job.config);
    const int threads = omp_get_max_threads();
    say("dem-worker " + std::string(engine_version()) + ": job '" + spec.name + "'");
    say("spheres " + std::to_string(n) + ", mobile " + std::to_string(job.n_mobile) + ", fixed " +
        std::to_string(n - job.n_mobile) + ", length unit " + std::to_string(job.length_unit));
    say("dt " + std::to_string(job.config.dt) + (job.dt_from_default ? " (default)" : "") +
        ", gamma_n " + std::to_string(job.gamma_n) + ", threads " + std::to_string(threads) +
        ", skin " + std::to_string(job.config.neighbour.skin));
    std::string has;
    for (const engine::Isa a : engine::available_isas())
        has += (has.empty() ? "" : ", ") + std::string(engine::to_string(a));
    say(std::string("vector path ") + engine::to_string(engine::active_isa()) + " (this CPU has " +
        has + (std::getenv("DEM_ISA") ? "; chosen by DEM_ISA)" : ")"));
    if (on_event)
        on_event(proto::worker::StartEvent{static_cast<std::int64_t>(n),
                                           static_cast<std::int64_t>(job.n_mobile), job.config.dt,
                                           threads, rc.max_steps});

    Series series;
    std::vector<StageRecord> stages(spec.protocol.size());
    std::size_t current = 0; // the stage running, or stages.size() once all have ended
    if (resuming) {
        const Resumed r =
            read_checkpoint(checkpoint_path, spec_text, job.input_sha256, sim, series, stages);
        if (r.created_at && !given.created_at)
            created_at = *r.created_at;
        current = r.stage;
        series.stage.clear();
        for (const std::int64_t step : series.step)
            series.stage.push_back(stage_of_step(stages, step));
        rc.resumed = true;
        rc.held_at_start = r.held;
        rc.wall_seconds_before = r.wall_seconds;
        say("resumed from checkpoint at step " + std::to_string(sim.step_count()) + ", stage " +
            std::to_string(current));
        if (on_event)
            on_event(proto::worker::ResumedEvent{sim.step_count()});
    }
    SeriesLog series_log((fs::path(out_dir) / proto::series::file_name).string(), series, say);
    auto last_checkpoint = std::chrono::steady_clock::now();
    using clock = std::chrono::steady_clock;
    auto last_report = clock::now() - std::chrono::seconds(10);
    // The job's progress, stages weighing equally: a relax stage with a kinetic-energy criterion
    // by the energy's way from its peak down to the threshold on a log scale (the steps when
    // they are further along); a tilt by its angle over max_angle, then its time after the
    // avalanche; else by steps over the stage's cap. It never goes back.
    // The step at which stage k ends by its own cap: its max_steps after its start, or the job's.
    auto stage_cap_of = [&](std::size_t k) {
        const std::optional<std::int64_t>& own = spec.protocol[k].max_steps;
        const std::int64_t start = stages[k].start_step;
        return own && *own <= rc.max_steps - start ? start + *own : rc.max_steps;
    };
    double energy_peak = 0, reported_fraction = 0;
    std::int64_t last_reported_step = -1;
    std::size_t peak_stage = stages.size();
    // A stage's own stop rule: run.stop unless it gives one (relax, compress, tap).
    auto stop_of = [&](const proto::StageSpec& st) {
        return st.stop_from_run ? spec.run.stop : st.stop;
    };
    auto job_fraction = [&](const engine::Sample& s, const proto::worker::StageProgress& stage) {
        const std::size_t k = static_cast<std::size_t>(stage.index);
        const StageRecord& rec = stages[k];
        if (peak_stage != k) {
            peak_stage = k;
            energy_peak = 0;
        }
        const std::int64_t cap = stage_cap_of(k);
        const double steps = cap > rec.start_step ? static_cast<double>(s.step - rec.start_step) /
                                                        static_cast<double>(cap - rec.start_step)
                                                  : 1.0;
        const double f = stage_fraction(spec.protocol[k], rec, s, stage, stop_of(spec.protocol[k]),
                                        steps, energy_peak);
        const double whole = (static_cast<double>(k) + f) / static_cast<double>(stages.size());
        reported_fraction = std::max(reported_fraction, whole);
        return reported_fraction;
    };
    auto report = [&](const engine::Sample& s, const proto::worker::StageProgress& stage,
                      bool force = false) {
        const double fraction = job_fraction(s, stage); // every sample: it tracks the peak
        const auto now = clock::now();
        const bool final = force || s.step >= rc.max_steps;
        if (!on_event || (now - last_report < std::chrono::milliseconds(250) && !final) ||
            s.step == last_reported_step)
            return;
        last_report = now;
        last_reported_step = s.step;
        series_log.flush(); // the live series has what the progress says
        const double rate = s.wall_seconds > 0 ? static_cast<double>(s.step) / s.wall_seconds : 0;
        const double eta = estimate_eta(series, rc, rate);
        proto::worker::ProgressEvent p;
        p.step = s.step;
        p.time = s.time;
        p.kinetic_energy = s.obs.kinetic_energy_per_sphere;
        p.mean_height = s.obs.mean_height;
        p.mean_height_normalised = s.mean_height_normalised;
        p.max_velocity = s.obs.max_velocity;
        p.max_force = s.obs.max_force;
        p.fraction = fraction;
        p.steps_per_second = rate;
        p.eta_seconds = eta;
        if (stages.size() > 1 || !std::holds_alternative<proto::RelaxStage>(spec.protocol[0].kind))
            p.stage = stage;
        on_event(p);
    };
    // The job's series has each step once: a stage's first sample is the last one's final.
    auto add_to_series = [&](const engine::Sample& s) {
        if (series.step.empty() || s.step > series.step.back()) {
            series.add(s, sim.max_overlap_fraction(), stage_of_step(stages, s.step));
            series_log.append_last(series);
        }
    };
    auto checkpoint_due = [&] {
        return std::chrono::duration<double>(clock::now() - last_checkpoint).count() >=
               spec.run.checkpoint_every_seconds;
    };
    auto checkpoint = [&](const engine::Simulation& s, std::int64_t held, double wall) {
        write_checkpoint(checkpoint_path, spec_text, provenance_text(), s, held, wall, series,
                         stages, current);
        last_checkpoint = clock::now();
        if (on_event)
            on_event(proto::worker::CheckpointEvent{s.step_count()});
    };
    auto unwrapped_by_id = [&] {
        const engine::Particles& q = sim.particles();
        std::vector<Vec3> x(n);
        for (std::size_t i = 0; i < n; ++i)
            x[static_cast<std::size_t>(q.id[i])] = q.position[i] + q.wrap_offset[i];
        return x;
    };
    auto wrapped_by_id = [&] {
        const engine::Particles& q = sim.particles();
        std::vector<Vec3> x(n);
        for (std::size_t i = 0; i < n; ++i)
            x[static_cast<std::size_t>(q.id[i])] = q.position[i];
        return x;
    };

    // The protocol: each stage from the state the last one left. A stage ends by its own rule
    // (relax: its stop criteria, or its own max_steps; tilt: the avalanche recorded, or
    // max_angle; compress: the target held, or unloaded; tap: every tap relaxed) and the next
    // begins; a job cap, a cancel, a suspend or a blow-up ends the job.
    engine::RelaxationResult r;
    bool completed = true;
    StageContext context{sim,
                         reference,
                         initial_mean_height,
                         job.container,
                         spec.analysis.interior_margin,
                         spec.fixed.boundary_distance,
                         [&](const engine::Sample& s, const proto::worker::StageProgress& p) {
                             add_to_series(s);
                             report(s, p);
                         },
                         [&](const engine::Simulation& s, double wall, std::int64_t held) {
                             if (checkpoint_due())
                                 checkpoint(s, held, wall);
                         }};
    for (; current < stages.size(); ++current) {
        const proto::StageSpec& st = spec.protocol[current];
        StageRecord& rec = stages[current];
        const bool stage_resumed = rc.resumed && rec.started;
        if (!rec.started) {
            rec.started = true;
            rec.kind = std::string(proto::stage_kind(st));
            rec.name = st.name;
            rec.start_step = sim.step_count();
            rec.start_position = unwrapped_by_id();
            begin_stage(st, rec, context);
            say("stage " + std::to_string(current) + " (" + rec.kind + " '" + rec.name +
                "') begins at step " + std::to_string(rec.start_step));
        }
        engine::RunControls sc = rc;
        sc.resumed = stage_resumed;
        if (!stage_resumed) {
            sc.held_at_start = 0;
        }
        const std::int64_t stage_cap = stage_cap_of(current);
        sc.max_steps = stage_cap;
        if (!std::holds_alternative<proto::TiltStage>(st.kind)) {
            proto::RunSpec stage_run = spec.run;
            stage_run.stop = stop_of(st);
            sc.stop = controls_from(stage_run, options.cancel).stop;
        }
        const StageOutcome o = run_stage(st, current, rec, context, sc);
        r.reason = o.reason;
        r.message = o.message;
        r.steps = sim.step_count();
        r.wall_seconds = o.wall_seconds;
        r.held = o.held;
        r.last = o.last;
        rec.stop_reason = o.stop_reason;
        // A relax without a stop rule ends by its steps, as asked; any stage by its own cap.
        const bool relax_without_stop =
            std::holds_alternative<proto::RelaxStage>(st.kind) && !sc.stop;
        const bool by_rule = o.reason == engine::StopReason::converged ||
                             (o.reason == engine::StopReason::max_steps &&
                              (relax_without_stop || stage_cap < rc.max_steps));
        rc.wall_seconds_before = r.wall_seconds;
        rc.resumed = false;
        if (r.reason == engine::StopReason::suspended)
            break;
        rec.ended = true;
        rec.end_step = sim.step_count();
        const engine::Observables moved =
            engine::measure(sim.particles(), sim.config().gravity, rec.start_position);
        rec.mean_displacement = moved.mean_displacement;
        rec.max_displacement = moved.max_displacement;
        rec.final_position = wrapped_by_id();
        say("stage " + std::to_string(current) + " ends at step " + std::to_string(rec.end_step) +
            ": " + rec.stop_reason + " (" + r.message + ")");
        if (!by_rule) {
            completed = false;
            break;
        }
    }

    // The last sample, always reported: the run's end (a convergence, a stage's end) comes at
    // any time, not only at max_steps.
    if (r.reason != engine::StopReason::suspended && !stages.empty()) {
        const std::size_t k = std::min(current, stages.size() - 1);
        report(r.last, last_progress(spec.protocol[k], k, stages[k]), true);
    }
    series_log.flush();

    JobOutcome out;
    out.relaxation = r;
    if (r.reason == engine::StopReason::suspended) {
        write_checkpoint(checkpoint_path, spec_text, provenance_text(), sim, r.held, r.wall_seconds,
                         series, stages, current);
        say("suspended at step " + std::to_string(sim.step_count()) + ": checkpoint written");
        out.exit = Exit::suspended;
        out.summary = {{"stop_reason", "suspended"}, {"steps", sim.step_count()}};
        return out;
    }
    const bool met_goal = completed;
    out.exit = met_goal                                    ? Exit::ok
               : r.reason == engine::StopReason::cancelled ? Exit::cancelled
               : r.reason == engine::StopReason::blow_up   ? Exit::blow_up
                                                           : Exit::cap_reached;

    // Final state by global id (the engine reorders spheres). The forces on fixed spheres are
    // their pairs' (gravity included) from the last step; pairs of two fixed spheres are not
    // listed.
    const auto& p = sim.particles();
    std::vector<Vec3> x(n), v(n), w(n), f(n);
    std::vector<std::int32_t> contacts(n);
    const std::vector<int> counts = sim.contact_counts();
    double contacts_mobile = 0;
    for (std::size_t i = 0; i < n; ++i) {
        const auto id = static_cast<std::size_t>(p.id[i]);
        x[id] = p.position[i];
        v[id] = p.velocity[i];
        w[id] = p.angular_velocity[i];
        f[id] = p.force[i];
        contacts[id] = counts[i];
        if (!p.fixed[i])
            contacts_mobile += counts[i];
    }
    const double z_mobile =
        job.n_mobile > 0 ? contacts_mobile / static_cast<double>(job.n_mobile) : 0.0;

    json summary = {
        {"name", spec.name},
        {"steps", r.steps},
        {"time", sim.time()},
        {"stop_reason", completed ? stages.back().stop_reason : engine::to_string(r.reason)},
        {"stop_message", r.message},
        {"converged", r.reason == engine::StopReason::converged},
        {"exit_code", proto::worker::code(out.exit)},
        {"spheres", n},
        {"mobile", job.n_mobile},
        {"fixed", n - job.n_mobile},
        {"dt", job.config.dt},
        {"gamma_n", job.gamma_n},
        {"length_unit", job.length_unit},
        {"initial_mean_height", initial_mean_height},
        {"final_mean_height", r.last.obs.mean_height},
        {"final_mean_height_normalised", r.last.mean_height_normalised},
        {"max_mean_height_normalised",
         series.mean_height_normalised.empty()
             ? 1.0
             : *std::max_element(series.mean_height_normalised.begin(),
                                 series.mean_height_normalised.end())},
        {"mean_displacement", r.last.obs.mean_displacement},
        {"max_displacement", r.last.obs.max_displacement},
        {"contact_number_mobile", z_mobile},
        {"kinetic_energy_per_sphere", r.last.obs.kinetic_energy_per_sphere},
        {"max_velocity", r.last.obs.max_velocity},
        {"max_force", r.last.obs.max_force},
        {"neighbour_builds", sim.neighbours().builds},
        {"threads", threads},
        {"isa", engine::to_string(engine::active_isa())},
        {"wall_seconds", r.wall_seconds},
        {"steps_per_second",
         r.wall_seconds > 0 ? static_cast<double>(r.steps) / r.wall_seconds : 0.0},
        {"engine_version", engine_version()},
        {"job_id", or_null(given.job_id)},
        {"sweep_id", or_null(given.sweep_id)},
        {"created_at", created_at},
        {"input_name", or_null(input_name)},
        {"input_sha256", job.input_sha256},
        {"host", or_null(host)},
    };
    if (r.reason == engine::StopReason::blow_up)
        summary["error"] = {{"code", "blow_up"}, {"message", r.message}};
    json stage_list = json::array();
    for (const StageRecord& s : stages)
        if (s.started)
            stage_list.push_back(stage_summary(s));
    summary["stages"] = std::move(stage_list);
    if (spec.material) {
        const proto::SiUnits u = proto::si_units(*spec.material);
        summary["units"] = {{"length_m", u.length_m},
                            {"time_s", u.time_s},
                            {"force_n", u.force_n},
                            {"stress_pa", u.stress_pa}};
    }

    if (r.reason != engine::StopReason::blow_up) {
        const auto t0 = clock::now();
        sim.release_build_buffers(); // the job steps no more: room for the analysis
        // The final packing in the cell as the stages left it (an isotropic compression scales
        // it; walls added by a stage, a piston, are not part of the container's analysis).
        engine::Container final_container = job.container;
        if (auto* box = std::get_if<engine::BoxContainer>(&final_container)) {
            box->lo = sim.config().domain.lo;
            box->hi = sim.config().domain.hi;
        }
        const AnalysisResults analysis = analyse(spec.analysis, job, sim, x, final_container);
        summary["analysis"] = analysis.headline();
        summary["analysis_seconds"] = std::chrono::duration<double>(clock::now() - t0).count();
        const json full_spec = proto::to_json(spec);
        write_file_atomically((fs::path(out_dir) / "result.h5").string(), [&](H5File& h5) {
            std::vector<std::int64_t> ids(n);
            for (std::size_t i = 0; i < n; ++i)
                ids[i] = static_cast<std::int64_t>(i);
            h5.write("/particles/id", ids);
            h5.write("/particles/diameter", job.diameter);
            h5.write("/particles/fixed", job.fixed);
            write_rows3(h5, "/particles/initial/position", job.initial_position);
            write_rows3(h5, "/particles/initial/position_input_units", job.initial_position,
                        job.length_unit);
            write_rows3(h5, "/particles/final/position", x);
            write_rows3(h5, "/particles/final/position_input_units", x, job.length_unit);
            write_rows3(h5, "/particles/final/velocity", v);
            write_rows3(h5, "/particles/final/angular_velocity", w);
            write_rows3(h5, "/particles/final/force", f);
            h5.write("/particles/final/contact_number", contacts);
            h5.write("/series/step", series.step);
            h5.write("/series/time", series.time);
            h5.write("/series/mean_height", series.mean_height);
            h5.write("/series/mean_height_normalised", series.mean_height_normalised);
            h5.write("/series/kinetic_energy", series.kinetic_energy);
            h5.write("/series/kinetic_energy_total", series.kinetic_energy_total);
            h5.write("/series/kinetic_energy_translational", series.kinetic_translational);
            h5.write("/series/kinetic_energy_rotational", series.kinetic_rotational);
            h5.write("/series/max_velocity", series.max_velocity);
            h5.write("/series/max_force", series.max_force);
            h5.write("/series/mean_force", series.mean_force);
            h5.write("/series/mean_displacement", series.mean_displacement);
            h5.write("/series/max_overlap", series.max_overlap);
            h5.write("/series/wall_seconds", series.wall_seconds);
            h5.write("/series/stage", series.stage);
            h5.write_attribute("/", "spec", full_spec.dump());
            h5.write_attribute("/", "engine_version", engine_version());
            // Provenance: strings, a null written as "" (docs/results.md).
            h5.write_attribute("/", "job_id", given.job_id.value_or(""));
            h5.write_attribute("/", "sweep_id", given.sweep_id.value_or(""));
            h5.write_attribute("/", "created_at", created_at);
            h5.write_attribute("/", "input_name", input_name.value_or(""));
            h5.write_attribute("/", "input_sha256", job.input_sha256);
            h5.write_attribute("/", "host", host.value_or(""));
            h5.write_attribute("/", "threads", static_cast<std::int64_t>(threads));
            h5.write_attribute("/", "stop_reason", summary["stop_reason"].get<std::string>());
            for (std::size_t k = 0; k < stages.size(); ++k)
                if (stages[k].started)
                    write_stage(h5, k, stages[k]);
            h5.write_attribute("/", "summary", summary.dump());
            h5.write_attribute("/", "length_unit", job.length_unit);
            h5.write_attribute("/", "dt", job.config.dt);
            h5.write_attribute("/", "wall_seconds", r.wall_seconds);
            analysis.write(h5);
        });
        write_xdmf((fs::path(out_dir) / "result.xdmf").string(), n,
                   spec.analysis.contacts ? analysis.contacts.n_pairs : 0, spec.analysis.stress);
    }
    write_json_atomically((fs::path(out_dir) / "summary.json").string(), summary);
    std::error_code ignored;
    fs::remove(checkpoint_path, ignored);
    say("end: " + summary["stop_reason"].get<std::string>() + " (" + r.message + ") after " +
        std::to_string(r.steps) + " steps, " + std::to_string(r.wall_seconds) + " s");
    out.summary = std::move(summary);
    return out;
}

} // namespace dem::server
