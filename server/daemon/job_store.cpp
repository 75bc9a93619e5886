#include "server/daemon/job_store.hpp"

namespace dem::server::daemon {

namespace {

constexpr const char* job_columns =
    "seq, id, name, state, priority, spec, idempotency_key, request_hash, submitted_at, "
    "started_at, finished_at, progress, stop_reason, error_code, error_message, summary, "
    "exit_code, attempts, cancel_requested, worker_pid, sweep_id, parameters, input_id, "
    "input_name, executor, slurm_job_id";

constexpr const char* sweep_columns =
    "seq, id, name, mode, parameters, priority, idempotency_key, request_hash, created_at";

JobRecord read_job(const Statement& s) {
    JobRecord r;
    r.seq = s.int64(0);
    r.id = s.text(1);
    r.name = s.text(2);
    r.state = s.text(3);
    r.priority = s.int64(4);
    r.spec = s.text(5);
    r.idempotency_key = s.opt_text(6);
    r.request_hash = s.opt_text(7);
    r.submitted_at = s.int64(8);
    r.started_at = s.opt_int64(9);
    r.finished_at = s.opt_int64(10);
    r.progress = s.opt_text(11);
    r.stop_reason = s.opt_text(12);
    r.error_code = s.opt_text(13);
    r.error_message = s.opt_text(14);
    r.summary = s.opt_text(15);
    r.exit_code = s.opt_int64(16);
    r.attempts = s.int64(17);
    r.cancel_requested = s.int64(18) != 0;
    r.worker_pid = s.opt_int64(19);
    r.sweep_id = s.opt_text(20);
    r.parameters = s.opt_text(21);
    r.input_id = s.opt_text(22);
    r.input_name = s.opt_text(23);
    r.executor = s.opt_text(24);
    r.slurm_job_id = s.opt_text(25);
    return r;
}

SweepRecord read_sweep(const Statement& s) {
    SweepRecord r;
    r.seq = s.int64(0);
    r.id = s.text(1);
    r.name = s.text(2);
    r.mode = s.text(3);
    r.parameters = s.text(4);
    r.priority = s.int64(5);
    r.idempotency_key = s.opt_text(6);
    r.request_hash = s.opt_text(7);
    r.created_at = s.int64(8);
    return r;
}

// The first column of every row: an id.
std::vector<std::string> read_ids(Statement& s) {
    std::vector<std::string> out;
    while (s.step())
        out.push_back(s.text(0));
    return out;
}

std::vector<JobRecord> read_jobs(Statement& s) {
    std::vector<JobRecord> out;
    while (s.step())
        out.push_back(read_job(s));
    return out;
}

} // namespace

bool is_state(const std::string& s) {
    return s == state::queued || s == state::running || is_terminal(s);
}

bool is_terminal(const std::string& s) {
    return s == state::succeeded || s == state::failed || s == state::cancelled;
}

const std::vector<Migration>& JobStore::default_migrations() {
    static const std::vector<Migration> m = {
        {1, R"sql(
CREATE TABLE jobs (
    seq             INTEGER PRIMARY KEY AUTOINCREMENT,
    id              TEXT NOT NULL UNIQUE,
    name            TEXT NOT NULL,
    state           TEXT NOT NULL
                    CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    priority        INTEGER NOT NULL DEFAULT 0,
    spec            TEXT NOT NULL,
    idempotency_key TEXT UNIQUE,
    request_hash    TEXT,
    submitted_at    INTEGER NOT NULL,
    started_at      INTEGER,
    finished_at     INTEGER,
    progress        TEXT,
    stop_reason     TEXT,
    error_code      TEXT,
    error_message   TEXT,
    summary         TEXT,
    exit_code       INTEGER
);
CREATE INDEX jobs_queue ON jobs (state, priority DESC, seq);
CREATE TABLE inputs (
    id         TEXT PRIMARY KEY,
    size       INTEGER NOT NULL,
    spheres    INTEGER NOT NULL,
    sha256     TEXT NOT NULL,
    created_at INTEGER NOT NULL
);
)sql"},
        // v2: restart bookkeeping (crash safety): worker starts, cancel requests that must
        // survive a restart, and the worker's pid to find orphans.
        {2, R"sql(
ALTER TABLE jobs ADD COLUMN attempts INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN cancel_requested INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN worker_pid INTEGER;
)sql"},
        // v3: sweeps, the input a job reads (to remove inputs no job reads any more) and the
        // name it was uploaded under (provenance).
        {3, R"sql(
CREATE TABLE sweeps (
    seq             INTEGER PRIMARY KEY AUTOINCREMENT,
    id              TEXT NOT NULL UNIQUE,
    name            TEXT NOT NULL,
    mode            TEXT NOT NULL CHECK (mode IN ('product', 'zip')),
    parameters      TEXT NOT NULL,
    priority        INTEGER NOT NULL DEFAULT 0,
    idempotency_key TEXT UNIQUE,
    request_hash    TEXT,
    created_at      INTEGER NOT NULL
);
ALTER TABLE jobs ADD COLUMN sweep_id TEXT;
ALTER TABLE jobs ADD COLUMN parameters TEXT;
ALTER TABLE jobs ADD COLUMN input_id TEXT;
ALTER TABLE jobs ADD COLUMN input_name TEXT;
ALTER TABLE inputs ADD COLUMN name TEXT;
ALTER TABLE inputs ADD COLUMN last_upload_at INTEGER;
ALTER TABLE inputs ADD COLUMN used INTEGER NOT NULL DEFAULT 0;
UPDATE jobs SET input_id = json_extract(spec, '$.packing.input') WHERE json_valid(spec);
UPDATE inputs SET last_upload_at = created_at,
    used = EXISTS (SELECT 1 FROM jobs WHERE jobs.input_id = inputs.id);
CREATE INDEX jobs_sweep ON jobs (sweep_id, seq);
CREATE INDEX jobs_input ON jobs (input_id);
CREATE INDEX jobs_finished ON jobs (finished_at);
)sql"},
        // v4: where a job runs (docs/cluster.md): the executor of its last start and, on Slurm,
        // its batch job's id, to re-attach to it after a restart.
        {4, R"sql(
ALTER TABLE jobs ADD COLUMN executor TEXT;
ALTER TABLE jobs ADD COLUMN slurm_job_id TEXT;
)sql"},
    };
    return m;
}

JobStore::JobStore(const std::string& path, const std::vector<Migration>& migrations) : db_(path) {
    sqlite3_busy_timeout(db_.handle(), 5000);
    db_.exec("PRAGMA journal_mode = WAL");
    db_.exec("PRAGMA synchronous = FULL");
    db_.exec("PRAGMA foreign_keys = ON");
    migrate(migrations);
}

void JobStore::migrate(const std::vector<Migration>& migrations) {
    {
        Transaction t(db_);
        db_.exec("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL)");
        Statement count(db_, "SELECT count(*) FROM schema_version");
        count.step();
        if (count.int64(0) == 0)
            db_.exec("INSERT INTO schema_version (version) VALUES (0)");
        t.commit();
    }
    const int current = schema_version();
    int latest = 0;
    for (const Migration& m : migrations)
        latest = std::max(latest, m.version);
    if (current > latest)
        throw std::runtime_error("the database has schema version " + std::to_string(current) +
                                 ", newer than this demd (" + std::to_string(latest) +
                                 "): use a newer demd");
    for (const Migration& m : migrations) {
        if (m.version <= schema_version())
            continue;
        Transaction t(db_);
        db_.exec(m.sql);
        Statement bump(db_, "UPDATE schema_version SET version = ?1");
        bump.bind(1, m.version).run();
        t.commit();
    }
}

int JobStore::schema_version() const {
    Statement s(db_, "SELECT version FROM schema_version");
    if (!s.step())
        return 0;
    return static_cast<int>(s.int64(0));
}

void JobStore::insert(const JobRecord& r) {
    Statement s(db_, "INSERT INTO jobs (id, name, state, priority, spec, idempotency_key, "
                     "request_hash, submitted_at, sweep_id, parameters, input_id, input_name) "
                     "VALUES (?1, ?2, 'queued', ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)");
    s.bind(1, r.id)
        .bind(2, r.name)
        .bind(3, r.priority)
        .bind(4, r.spec)
        .bind(5, r.idempotency_key)
        .bind(6, r.request_hash)
        .bind(7, r.submitted_at)
        .bind(8, r.sweep_id)
        .bind(9, r.parameters)
        .bind(10, r.input_id)
        .bind(11, r.input_name);
    s.run();
    if (r.input_id) {
        Statement used(db_, "UPDATE inputs SET used = 1 WHERE id = ?1");
        used.bind(1, *r.input_id).run();
    }
}

std::optional<JobRecord> JobStore::get(const std::string& id) const {
    Statement s(db_, std::string("SELECT ") + job_columns + " FROM jobs WHERE id = ?1");
    s.bind(1, id);
    if (!s.step())
        return std::nullopt;
    return read_job(s);
}

std::optional<JobRecord> JobStore::find_by_idempotency_key(const std::string& key) const {
    Statement s(db_,
                std::string("SELECT ") + job_columns + " FROM jobs WHERE idempotency_key = ?1");
    s.bind(1, key);
    if (!s.step())
        return std::nullopt;
    return read_job(s);
}

std::vector<JobRecord> JobStore::list(const JobFilter& f) const {
    // Every filter is in the query; an absent one matches everything (?N IS NULL).
    Statement s(db_, std::string("SELECT ") + job_columns +
                         " FROM jobs WHERE (?1 IS NULL OR state = ?1)"
                         " AND (?2 IS NULL OR substr(name, 1, length(?2)) = ?2)"
                         " AND (?3 IS NULL OR sweep_id = ?3)"
                         " AND (?4 IS NULL OR submitted_at >= ?4)"
                         " AND (?5 IS NULL OR seq < ?5)"
                         " ORDER BY seq DESC LIMIT ?6");
    auto opt = [](const std::string& v) {
        return v.empty() ? std::nullopt : std::optional<std::string>(v);
    };
    s.bind(1, opt(f.state))
        .bind(2, opt(f.name_prefix))
        .bind(3, opt(f.sweep_id))
        .bind(4, f.since)
        .bind(5, f.before_seq)
        .bind(6, f.limit);
    return read_jobs(s);
}

std::optional<JobRecord> JobStore::next_queued() const {
    Statement s(db_, std::string("SELECT ") + job_columns +
                         " FROM jobs WHERE state = 'queued' ORDER BY priority DESC, seq ASC "
                         "LIMIT 1");
    if (!s.step())
        return std::nullopt;
    return read_job(s);
}

std::vector<JobRecord> JobStore::with_state(const std::string& st) const {
    Statement s(db_, std::string("SELECT ") + job_columns +
                         " FROM jobs WHERE state = ?1 ORDER BY priority DESC, seq ASC");
    s.bind(1, st);
    return read_jobs(s);
}

std::map<std::string, std::int64_t> JobStore::count_by_state() const {
    std::map<std::string, std::int64_t> out{{state::queued, 0},
                                            {state::running, 0},
                                            {state::succeeded, 0},
                                            {state::failed, 0},
                                            {state::cancelled, 0}};
    Statement s(db_, "SELECT state, count(*) FROM jobs GROUP BY state");
    while (s.step())
        out[s.text(0)] = s.int64(1);
    return out;
}

void JobStore::transition(const std::string& id, const char* from, const std::string& sql_set,
                          const std::function<void(Statement&)>& bind_extra) {
    Statement s(db_, "UPDATE jobs SET " + sql_set + " WHERE id = ?1 AND state = ?2");
    s.bind(1, id).bind(2, from);
    if (bind_extra)
        bind_extra(s);
    s.run();
    if (db_.changes() == 1)
        return;
    const auto r = get(id);
    if (!r)
        throw StateError("no job '" + id + "'");
    throw StateError("job " + id + " is " + r->state + ", not " + from);
}

void JobStore::mark_running(const std::string& id, std::int64_t now) {
    transition(id, state::queued,
               "state = 'running', started_at = COALESCE(started_at, ?3), "
               "attempts = attempts + 1",
               [&](Statement& s) { s.bind(3, now); });
}

void JobStore::set_worker_pid(const std::string& id, std::optional<std::int64_t> pid) {
    Statement s(db_, "UPDATE jobs SET worker_pid = ?2 WHERE id = ?1");
    s.bind(1, id).bind(2, pid).run();
}

void JobStore::set_executor(const std::string& id, const std::string& executor,
                            const std::optional<std::string>& slurm_job_id) {
    Statement s(db_, "UPDATE jobs SET executor = ?2, slurm_job_id = ?3 WHERE id = ?1");
    s.bind(1, id).bind(2, executor).bind(3, slurm_job_id).run();
}

void JobStore::set_progress(const std::string& id, const std::string& progress_json) {
    Statement s(db_, "UPDATE jobs SET progress = ?2 WHERE id = ?1 AND state = 'running'");
    s.bind(1, id).bind(2, progress_json).run();
}

void JobStore::request_cancel(const std::string& id) {
    transition(id, state::running, "cancel_requested = 1", {});
}

void JobStore::finish(const std::string& id, const JobOutcome& o, std::int64_t now) {
    if (!is_terminal(o.state))
        throw StateError("finish: '" + o.state + "' is not a final state");
    transition(id, state::running,
               "state = ?3, finished_at = ?4, stop_reason = ?5, error_code = ?6, "
               "error_message = ?7, summary = ?8, exit_code = ?9, worker_pid = NULL",
               [&](Statement& s) {
                   s.bind(3, o.state)
                       .bind(4, now)
                       .bind(5, o.stop_reason)
                       .bind(6, o.error_code)
                       .bind(7, o.error_message)
                       .bind(8, o.summary)
                       .bind(9, o.exit_code);
               });
}

void JobStore::cancel_queued(const std::string& id, std::int64_t now) {
    transition(id, state::queued,
               "state = 'cancelled', finished_at = ?3, stop_reason = 'cancelled', "
               "cancel_requested = 1",
               [&](Statement& s) { s.bind(3, now); });
}

void JobStore::requeue(const std::string& id) {
    transition(id, state::running, "state = 'queued', worker_pid = NULL", {});
}

void JobStore::erase(const std::string& id) {
    Statement del(db_, "DELETE FROM jobs WHERE id = ?1 AND state != 'running'");
    del.bind(1, id).run();
    if (db_.changes() == 1)
        return;
    if (!get(id))
        throw StateError("no job '" + id + "'");
    throw StateError("job " + id + " is running");
}

std::vector<std::string> JobStore::orphan_inputs(std::int64_t uploaded_before) const {
    Statement s(db_, "SELECT id FROM inputs WHERE used = 1 AND last_upload_at < ?1 AND NOT "
                     "EXISTS (SELECT 1 FROM jobs WHERE jobs.input_id = inputs.id)");
    s.bind(1, uploaded_before);
    return read_ids(s);
}

bool JobStore::erase_input(const std::string& id, std::int64_t uploaded_before) {
    Statement s(db_, "DELETE FROM inputs WHERE id = ?1 AND last_upload_at < ?2 AND NOT EXISTS "
                     "(SELECT 1 FROM jobs WHERE jobs.input_id = inputs.id)");
    s.bind(1, id).bind(2, uploaded_before).run();
    return db_.changes() == 1;
}

std::vector<std::string> JobStore::ended_before(std::int64_t before, std::int64_t limit) const {
    Statement s(db_, "SELECT id FROM jobs WHERE state IN ('succeeded', 'failed', 'cancelled') "
                     "AND finished_at < ?1 ORDER BY finished_at LIMIT ?2");
    s.bind(1, before).bind(2, limit);
    return read_ids(s);
}

void JobStore::insert_sweep(const SweepRecord& r, const std::vector<JobRecord>& jobs) {
    Transaction t(db_);
    Statement s(db_, "INSERT INTO sweeps (id, name, mode, parameters, priority, idempotency_key, "
                     "request_hash, created_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)");
    s.bind(1, r.id)
        .bind(2, r.name)
        .bind(3, r.mode)
        .bind(4, r.parameters)
        .bind(5, r.priority)
        .bind(6, r.idempotency_key)
        .bind(7, r.request_hash)
        .bind(8, r.created_at);
    s.run();
    for (const JobRecord& j : jobs)
        insert(j);
    t.commit();
}

std::optional<SweepRecord> JobStore::get_sweep(const std::string& id) const {
    Statement s(db_, std::string("SELECT ") + sweep_columns + " FROM sweeps WHERE id = ?1");
    s.bind(1, id);
    if (!s.step())
        return std::nullopt;
    return read_sweep(s);
}

std::optional<SweepRecord> JobStore::find_sweep_by_idempotency_key(const std::string& key) const {
    Statement s(db_,
                std::string("SELECT ") + sweep_columns + " FROM sweeps WHERE idempotency_key = ?1");
    s.bind(1, key);
    if (!s.step())
        return std::nullopt;
    return read_sweep(s);
}

std::vector<SweepRecord> JobStore::list_sweeps(std::optional<std::int64_t> before_seq,
                                               std::int64_t limit) const {
    Statement s(db_, std::string("SELECT ") + sweep_columns +
                         " FROM sweeps WHERE (?1 IS NULL OR seq < ?1) ORDER BY seq DESC LIMIT ?2");
    s.bind(1, before_seq).bind(2, limit);
    std::vector<SweepRecord> out;
    while (s.step())
        out.push_back(read_sweep(s));
    return out;
}

std::vector<JobRecord> JobStore::sweep_jobs(const std::string& sweep_id) const {
    Statement s(db_, std::string("SELECT ") + job_columns +
                         " FROM jobs WHERE sweep_id = ?1 ORDER BY seq ASC");
    s.bind(1, sweep_id);
    return read_jobs(s);
}

void JobStore::erase_sweep(const std::string& id) {
    Statement s(db_, "DELETE FROM sweeps WHERE id = ?1");
    s.bind(1, id).run();
}

std::vector<std::string> JobStore::empty_sweeps_before(std::int64_t before) const {
    Statement s(db_, "SELECT id FROM sweeps WHERE created_at < ?1 AND NOT EXISTS "
                     "(SELECT 1 FROM jobs WHERE jobs.sweep_id = sweeps.id)");
    s.bind(1, before);
    return read_ids(s);
}

void JobStore::insert_input(const InputRecord& r) {
    Statement s(db_, "INSERT OR IGNORE INTO inputs (id, size, spheres, sha256, created_at, name) "
                     "VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
    s.bind(1, r.id)
        .bind(2, r.size)
        .bind(3, r.spheres)
        .bind(4, r.sha256)
        .bind(5, r.created_at)
        .bind(6, r.name);
    s.run();
    // Uploaded again: its name when it had none, and the time, which keeps it from being removed
    // as an orphan before the job that is about to read it is submitted.
    Statement again(db_, "UPDATE inputs SET name = COALESCE(name, ?2), last_upload_at = ?3 "
                         "WHERE id = ?1");
    again.bind(1, r.id).bind(2, r.name).bind(3, r.created_at).run();
}

std::optional<InputRecord> JobStore::get_input(const std::string& id) const {
    Statement s(db_,
                "SELECT id, size, spheres, sha256, created_at, name FROM inputs WHERE id = ?1");
    s.bind(1, id);
    if (!s.step())
        return std::nullopt;
    return InputRecord{s.text(0), s.int64(1), s.int64(2), s.text(3), s.int64(4), s.opt_text(5)};
}

} // namespace dem::server::daemon
