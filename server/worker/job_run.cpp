#include "server/worker/job_run.hpp"

#include "engine/isa.hpp"
#include "proto/rfc3339.hpp"
#include "server/worker/checkpoint.hpp"
#include "server/worker/results.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>

namespace dem::server {

namespace {

namespace fs = std::filesystem;
using engine::Vec3;
using nlohmann::json;
using steady = std::chrono::steady_clock;

// The engine's controls of a run section: caps, sample cadence, the stop rule.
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

// A stage's own stop rule: run.stop unless it gives one.
std::optional<proto::StopSpec> stop_of(const proto::JobSpec& spec, const proto::StageSpec& st) {
    return st.stop_from_run ? spec.run.stop : st.stop;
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

std::optional<std::string> host_name() {
    char buf[256] = {};
    if (::gethostname(buf, sizeof buf - 1) != 0 || buf[0] == '\0')
        return std::nullopt;
    return std::string(buf);
}

// Makes the output folder; whether the run continues from a checkpoint there.
bool resumes(const std::string& out_dir, const RunOptions& options,
             const std::string& checkpoint_path) {
    fs::create_directories(out_dir);
    return options.resume && fs::exists(checkpoint_path);
}

std::vector<StageRecord> records_for(const proto::JobSpec& spec) {
    std::vector<StageRecord> r;
    for (const proto::StageSpec& st : spec.protocol)
        r.push_back(make_stage_record(st));
    return r;
}

} // namespace

ProgressReporter::ProgressReporter(const proto::JobSpec& spec, const engine::RunControls& controls,
                                   const std::vector<StageRecord>& stages, const Series& series,
                                   const EventSink& on_event)
    : spec_(spec), controls_(controls), stages_(stages), series_(series), on_event_(on_event),
      peak_stage_(stages.size()) {}

std::int64_t ProgressReporter::stage_cap(std::size_t k) const {
    const std::optional<std::int64_t>& own = spec_.protocol[k].max_steps;
    const std::int64_t start = stages_[k].start_step;
    return own && *own <= controls_.max_steps - start ? start + *own : controls_.max_steps;
}

double ProgressReporter::fraction(const engine::Sample& s,
                                  const proto::worker::StageProgress& stage) {
    const auto k = static_cast<std::size_t>(stage.index);
    const StageRecord& rec = stages_[k];
    if (peak_stage_ != k) {
        peak_stage_ = k;
        energy_peak_ = 0;
    }
    const std::int64_t cap = stage_cap(k);
    const double steps = cap > rec.start_step ? static_cast<double>(s.step - rec.start_step) /
                                                    static_cast<double>(cap - rec.start_step)
                                              : 1.0;
    const double f = stage_fraction(spec_.protocol[k], rec, s, stop_of(spec_, spec_.protocol[k]),
                                    steps, energy_peak_);
    const double whole = (static_cast<double>(k) + f) / static_cast<double>(stages_.size());
    reported_fraction_ = std::max(reported_fraction_, whole);
    return reported_fraction_;
}

void ProgressReporter::sample(const engine::Sample& s, const proto::worker::StageProgress& stage,
                              bool force, const std::function<void()>& before_event) {
    const double f = fraction(s, stage); // every sample: it tracks the peak
    const auto now = steady::now();
    const bool final = force || s.step >= controls_.max_steps;
    if (!on_event_ || (now - last_report_ < std::chrono::milliseconds(250) && !final) ||
        s.step == last_reported_step_)
        return;
    last_report_ = now;
    last_reported_step_ = s.step;
    before_event();
    const double rate = s.wall_seconds > 0 ? static_cast<double>(s.step) / s.wall_seconds : 0;
    proto::worker::ProgressEvent p;
    p.step = s.step;
    p.time = s.time;
    p.kinetic_energy = s.obs.kinetic_energy_per_sphere;
    p.mean_height = s.obs.mean_height;
    p.mean_height_normalised = s.mean_height_normalised;
    p.max_velocity = s.obs.max_velocity;
    p.max_force = s.obs.max_force;
    p.fraction = f;
    p.steps_per_second = rate;
    p.eta_seconds = estimate_eta(series_, controls_, rate);
    if (!proto::plain_relaxation(spec_))
        p.stage = stage;
    on_event_(p);
}

JobRun::JobRun(const proto::JobSpec& spec, PreparedJob job, const std::string& out_dir,
               const RunOptions& options, const EventSink& on_event)
    : spec_(spec), job_(std::move(job)), out_dir_(out_dir),
      checkpointer_((fs::path(out_dir) / proto::worker::checkpoint_file).string(),
                    spec.run.checkpoint_every_seconds),
      options_(options), on_event_(on_event),
      resuming_(resumes(out_dir, options, checkpointer_.path())),
      log_(fs::path(out_dir) / "log.txt", resuming_ ? std::ios::app : std::ios::trunc),
      n_(job_.particles.n_owned),
      initial_mean_height_(engine::measure(job_.particles, job_.config.gravity, {}).mean_height),
      controls_(controls_from(spec.run, options.cancel)), spec_text_(proto::to_json(spec).dump()),
      // Provenance (docs/results.md): created_at defaults to when this run began, and a resume
      // keeps the one its checkpoint has.
      created_at_(options.provenance.created_at.value_or(proto::format_rfc3339(
          std::chrono::floor<std::chrono::milliseconds>(options.provenance.started)
              .time_since_epoch()
              .count()))),
      input_name_(options.provenance.input_name ? options.provenance.input_name : job_.input_name),
      host_(host_name()), sim_(std::move(job_.particles), job_.config),
      threads_(omp_get_max_threads()), stages_(records_for(spec)),
      progress_(spec, controls_, stages_, series_, on_event) {
    controls_.suspend = options.suspend;
    if (options.suspend_at_step)
        controls_.suspend_at_step = *options.suspend_at_step;
}

JobRun::~JobRun() = default;

void JobRun::say(const std::string& line) {
    log_ << line << '\n' << std::flush;
}

std::string JobRun::provenance_text() const {
    return json{{"created_at", created_at_}, {"input_sha256", job_.input_sha256}}.dump();
}

void JobRun::begin() {
    say("dem-worker " + std::string(engine_version()) + ": job '" + spec_.name + "'");
    say("spheres " + std::to_string(n_) + ", mobile " + std::to_string(job_.n_mobile) + ", fixed " +
        std::to_string(n_ - job_.n_mobile) + ", length unit " + std::to_string(job_.length_unit));
    say("dt " + std::to_string(job_.config.dt) + (job_.dt_from_default ? " (default)" : "") +
        ", gamma_n " + std::to_string(job_.gamma_n) + ", threads " + std::to_string(threads_) +
        ", skin " + std::to_string(job_.config.neighbour.skin));
    std::string has;
    for (const engine::Isa a : engine::available_isas())
        has += (has.empty() ? "" : ", ") + std::string(engine::to_string(a));
    say(std::string("vector path ") + engine::to_string(engine::active_isa()) + " (this CPU has " +
        has + (std::getenv("DEM_ISA") ? "; chosen by DEM_ISA)" : ")"));
    if (on_event_)
        on_event_(proto::worker::StartEvent{static_cast<std::int64_t>(n_),
                                            static_cast<std::int64_t>(job_.n_mobile),
                                            job_.config.dt, threads_, controls_.max_steps});
}

void JobRun::resume() {
    if (resuming_) {
        const CheckpointRead read = read_checkpoint(checkpointer_.path(), spec_, spec_text_,
                                                    job_.input_sha256, sim_, series_, stages_);
        if (read.resumed) {
            const Resumed& r = *read.resumed;
            if (r.created_at && !options_.provenance.created_at)
                created_at_ = *r.created_at;
            current_ = r.stage;
            series_.stage.clear();
            for (const std::int64_t step : series_.step)
                series_.stage.push_back(stage_of_step(stages_, step));
            controls_.resumed = true;
            controls_.wall_seconds_before = r.wall_seconds;
            say("resumed from checkpoint at step " + std::to_string(sim_.step_count()) +
                ", stage " + std::to_string(current_));
            if (on_event_)
                on_event_(proto::worker::ResumedEvent{sim_.step_count()});
        } else {
            say(read.restart_reason);
        }
    }
    series_log_ =
        std::make_unique<SeriesLog>((fs::path(out_dir_) / proto::series::file_name).string(),
                                    series_, [this](const std::string& line) { say(line); });
    checkpointer_.start_clock();
}

void JobRun::on_sample(const engine::Sample& s, const proto::worker::StageProgress& stage) {
    // The job's series has each step once: a stage's first sample is the last one's final.
    if (series_.step.empty() || s.step > series_.step.back()) {
        series_.add(s, sim_.max_overlap_fraction(), stage_of_step(stages_, s.step));
        series_log_->append_last(series_);
    }
    progress_.sample(s, stage, false, [this] { series_log_->flush(); });
}

void JobRun::write_checkpoint_now(const engine::Simulation& sim, double wall_seconds) {
    const std::string provenance = provenance_text();
    checkpointer_.write({spec_text_, provenance, wall_seconds, series_, stages_, current_}, sim);
}

void JobRun::checkpoint_if_due(const engine::Simulation& sim, double wall_seconds) {
    if (!checkpointer_.due())
        return;
    write_checkpoint_now(sim, wall_seconds);
    if (on_event_)
        on_event_(proto::worker::CheckpointEvent{sim.step_count()});
}

std::vector<Vec3> JobRun::positions_by_id(bool unwrapped) const {
    const engine::Particles& q = sim_.particles();
    std::vector<Vec3> x(n_);
    for (std::size_t i = 0; i < n_; ++i)
        x[static_cast<std::size_t>(q.id[i])] =
            unwrapped ? q.position[i] + q.wrap_offset[i] : q.position[i];
    return x;
}

void JobRun::end_stage(std::size_t k) {
    StageRecord& rec = stages_[k];
    rec.ended = true;
    rec.end_step = sim_.step_count();
    const engine::Observables moved =
        engine::measure(sim_.particles(), sim_.config().gravity, rec.start_position);
    rec.mean_displacement = moved.mean_displacement;
    rec.max_displacement = moved.max_displacement;
    rec.final_position = positions_by_id(false);
    say("stage " + std::to_string(k) + " ends at step " + std::to_string(rec.end_step) + ": " +
        rec.stop_reason + " (" + last_.message + ")");
}

void JobRun::run_stages() {
    StageContext context{sim_,
                         job_.initial_position, // by id, as the particles
                         initial_mean_height_,
                         job_.container,
                         spec_.analysis.interior_margin,
                         spec_.fixed.boundary_distance};
    const StageHooks hooks{
        [this](const engine::Sample& s, const proto::worker::StageProgress& p) { on_sample(s, p); },
        [this](const engine::Simulation& s, double wall) { checkpoint_if_due(s, wall); }};
    for (; current_ < stages_.size(); ++current_) {
        const proto::StageSpec& st = spec_.protocol[current_];
        StageRecord& rec = stages_[current_];
        const bool stage_resumed = controls_.resumed && rec.started;
        if (!rec.started) {
            rec.started = true;
            rec.name = st.name;
            rec.start_step = sim_.step_count();
            rec.start_position = positions_by_id(true);
            begin_stage(st, rec, context);
            say("stage " + std::to_string(current_) + " (" + std::string(kind_name(rec)) + " '" +
                rec.name + "') begins at step " + std::to_string(rec.start_step));
        }
        engine::RunControls stage_controls = controls_;
        stage_controls.resumed = stage_resumed;
        const std::int64_t cap = progress_.stage_cap(current_);
        stage_controls.max_steps = cap;
        proto::RunSpec stage_run = spec_.run;
        stage_run.stop = stop_of(spec_, st);
        stage_controls.stop = controls_from(stage_run, options_.cancel).stop;

        last_ = run_stage(st, current_, rec, context, stage_controls, hooks);
        rec.stop_reason = last_.stop_reason;
        // A stage ends by its own rule, or by its own cap; the job's cap ends the job.
        const bool by_rule = last_.reason == engine::StopReason::converged ||
                             (last_.reason == engine::StopReason::max_steps &&
                              (last_.ran_as_asked || cap < controls_.max_steps));
        controls_.wall_seconds_before = last_.wall_seconds;
        controls_.resumed = false;
        if (last_.reason == engine::StopReason::suspended)
            return;
        end_stage(current_);
        if (!by_rule) {
            completed_ = false;
            return;
        }
    }
}

JobOutcome JobRun::finish() {
    const bool suspended = last_.reason == engine::StopReason::suspended;
    // The last sample, always reported: the run's end (a convergence, a stage's end) comes at
    // any time, not only at max_steps.
    if (!suspended && !stages_.empty()) {
        const std::size_t k = std::min(current_, stages_.size() - 1);
        progress_.sample(last_.last, stage_progress(spec_.protocol[k], k, stages_[k]), true,
                         [this] { series_log_->flush(); });
    }
    series_log_->flush();

    JobOutcome out;
    if (suspended) {
        write_checkpoint_now(sim_, last_.wall_seconds);
        say("suspended at step " + std::to_string(sim_.step_count()) + ": checkpoint written");
        out.exit = Exit::suspended;
        out.summary = {{"stop_reason", "suspended"}, {"steps", sim_.step_count()}};
        return out;
    }
    out.exit = completed_                                      ? Exit::ok
               : last_.reason == engine::StopReason::cancelled ? Exit::cancelled
               : last_.reason == engine::StopReason::blow_up   ? Exit::blow_up
                                                               : Exit::cap_reached;
    const RunEnd end{last_.reason, last_.message, sim_.step_count(), last_.wall_seconds,
                     last_.last,   completed_,    out.exit};
    const RunProvenance provenance{options_.provenance.job_id,
                                   options_.provenance.sweep_id,
                                   created_at_,
                                   input_name_,
                                   host_,
                                   threads_};
    out.summary = write_results(
        {out_dir_, spec_, job_, sim_, series_, stages_, initial_mean_height_, provenance, end});
    std::error_code ignored;
    fs::remove(checkpointer_.path(), ignored);
    say("end: " + out.summary["stop_reason"].get<std::string>() + " (" + last_.message +
        ") after " + std::to_string(end.steps) + " steps, " + std::to_string(end.wall_seconds) +
        " s");
    return out;
}

} // namespace dem::server
