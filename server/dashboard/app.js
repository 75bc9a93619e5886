// demd dashboard: a single-page app served by demd at /, /jobs/{id} and /sweeps/{id}
// (index.html loads this file from /dashboard/app.js). Hand-written ES2020, no framework, no build
// step, no network but demd's own /v1/ API (docs/service.md).
//
// Sign-in: when an API call answers 401 the token form is shown; the token is kept in
// sessionStorage ("demd.token") and sent as "Authorization: Bearer TOKEN". "#token=TOKEN" in the
// URL signs in once (it is moved to sessionStorage and stripped from the URL).
//
// Markup a test can count (tests/browser/test_dashboard.py reads it):
//   <svg class="plot" data-plot="NAME" data-x="..." data-y="...">   one per plot; NAME is
//       kinetic_energy, mean_height (paper Fig. 2), neighbours (Fig. 3), neighbours_contact
//       (Fig. 3 near r = d), rdf (Fig. 4), rdf_split (Fig. 4 from 1.2 d to 2.6 d), coordination,
//       force_distribution (job page), sweep (sweep page); a zoomed plot holds every sample too,
//       the ones outside its x range clipped;
//   <polyline data-series="KEY" data-points="N" data-drawn="V" points="...">  a line of the N
//       data samples given to the plot, V vertices: V = N (one per sample, in order) up to
//       MAX_VERTICES (20000) samples, beyond that the first, lowest, highest and last sample of
//       each half-pixel column; a value a log axis cannot show (<= 0) sits on its lower edge;
//   <g data-series="KEY" data-points="N"> with N <circle> or N <rect>  dots and bars;
//   <line class="stage-marker" data-stage="K">                        where the series' stage
//       column changes to K, labelled with that stage's name.
//   Series keys: kinetic_energy, mean_height_normalised; initial, final (Figs. 3, 4);
//   mobile, interior (coordination); p (force distribution); sweep: one per group of the other
//   parameters ("all" when there are none), as a line and as dots.
//   The job page's <main> carries data-job, data-state and data-samples (samples held).
'use strict';

const TOKEN_KEY = 'demd.token';
const ENDED = new Set(['succeeded', 'failed', 'cancelled']);
const SVGNS = 'http://www.w3.org/2000/svg';

// ---------------------------------------------------------------------------------------------
// Small helpers

function el(tag, attrs = {}, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) {
        if (v === null || v === undefined || v === false) continue;
        if (k === 'class') e.className = v;
        else if (k === 'text') e.textContent = v;
        else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
        else e.setAttribute(k, v === true ? '' : String(v));
    }
    for (const c of children.flat()) {
        if (c === null || c === undefined || c === false) continue;
        e.append(c instanceof Node ? c : document.createTextNode(String(c)));
    }
    return e;
}

function s(tag, attrs = {}, ...children) {
    const e = document.createElementNS(SVGNS, tag);
    for (const [k, v] of Object.entries(attrs)) {
        if (v === null || v === undefined) continue;
        if (k === 'text') e.textContent = v;
        else e.setAttribute(k, String(v));
    }
    for (const c of children.flat()) if (c) e.append(c);
    return e;
}

// replaceChildren without the null/false placeholders of conditional children
function put(node, ...kids) {
    node.replaceChildren(...kids.flat().filter((k) => k !== null && k !== undefined && k !== false));
}

function fmtNum(v, digits = 4) {
    if (v === null || v === undefined || v === '') return '—';
    if (typeof v !== 'number') return String(v);
    if (!Number.isFinite(v)) return String(v);
    if (v === 0) return '0';
    const a = Math.abs(v);
    if (a >= 1e6 || a < 1e-3) return expLabel(v, digits - 1);
    if (Number.isInteger(v)) return String(v);
    return String(Number(v.toPrecision(digits)));
}

// 1.2e-5 (not 1.20e-5, not 1.2e-05)
function expLabel(v, digits = 2) {
    const [m, e] = v.toExponential(digits).split('e');
    return String(Number(m)) + 'e' + Number(e);
}

function fmtInt(v) {
    if (v === null || v === undefined) return '—';
    return Number(v).toLocaleString('en-GB');
}

function fmtDate(iso) {
    if (!iso) return '—';
    const d = new Date(iso);
    if (Number.isNaN(d.getTime())) return iso;
    const p = (n) => String(n).padStart(2, '0');
    return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} ` +
        `${p(d.getHours())}:${p(d.getMinutes())}:${p(d.getSeconds())}`;
}

function fmtAgo(iso) {
    if (!iso) return '';
    const sec = (Date.now() - new Date(iso).getTime()) / 1000;
    if (!Number.isFinite(sec)) return '';
    if (sec < 0) return '';
    if (sec < 60) return `${Math.round(sec)} s ago`;
    if (sec < 3600) return `${Math.round(sec / 60)} min ago`;
    if (sec < 86400) return `${(sec / 3600).toFixed(1)} h ago`;
    return `${(sec / 86400).toFixed(1)} d ago`;
}

function fmtSeconds(sec) {
    if (sec === null || sec === undefined || !Number.isFinite(sec) || sec < 0) return '—';
    if (sec < 60) return `${sec.toFixed(sec < 10 ? 1 : 0)} s`;
    if (sec < 3600) return `${Math.floor(sec / 60)} min ${Math.round(sec % 60)} s`;
    return `${Math.floor(sec / 3600)} h ${Math.round((sec % 3600) / 60)} min`;
}

function fmtBytes(n) {
    if (n === null || n === undefined) return '—';
    const u = ['B', 'KiB', 'MiB', 'GiB', 'TiB'];
    let i = 0;
    let v = n;
    while (v >= 1024 && i < u.length - 1) { v /= 1024; i++; }
    return i === 0 ? `${n} B` : `${v.toFixed(v < 10 ? 2 : 1)} ${u[i]}`;
}

function stateBadge(state, extra) {
    return el('span', { class: `state state-${state || 'unknown'}`, 'data-state': state },
        state || '?', extra ? ` ${extra}` : '');
}

function progressFraction(job) {
    if (job.state === 'succeeded') return 1;
    const f = job.progress && job.progress.fraction;
    return typeof f === 'number' && Number.isFinite(f) ? Math.min(1, Math.max(0, f)) : 0;
}

function progressBar(job) {
    const f = progressFraction(job);
    const pct = Math.round(f * 1000) / 10;
    return el('div', { class: `bar bar-${job.state}`, role: 'progressbar', 'aria-valuemin': 0,
        'aria-valuemax': 100, 'aria-valuenow': pct, 'data-fraction': f },
    el('div', { class: 'bar-fill', style: `width: ${pct}%` }),
    el('span', { class: 'bar-label' }, `${pct.toFixed(pct >= 99.95 || pct === 0 ? 0 : 1)} %`));
}

// ---------------------------------------------------------------------------------------------
// API access, token and errors

class ApiError extends Error {
    constructor(status, code, message, details) {
        super(message);
        this.status = status;
        this.code = code;
        this.details = details;
    }
}

function token() {
    try { return sessionStorage.getItem(TOKEN_KEY) || ''; } catch (e) { return ''; }
}

function setToken(t) {
    try {
        if (t) sessionStorage.setItem(TOKEN_KEY, t);
        else sessionStorage.removeItem(TOKEN_KEY);
    } catch (e) { /* storage off: the token lives in memory only */ memoryToken = t; }
    document.getElementById('signout').hidden = !t;
}
let memoryToken = '';

function authHeaders(extra = {}) {
    const h = new Headers(extra);
    const t = token() || memoryToken;
    if (t) h.set('Authorization', `Bearer ${t}`);
    return h;
}

// fetch() of an API path: JSON back (or the Response itself with raw: true); errors as ApiError
// from the {"error": {"code", "message", "details"}} envelope.
async function api(path, { method = 'GET', body, raw = false, signal, headers } = {}) {
    let r;
    try {
        r = await fetch(path, { method, body, signal, headers: authHeaders(headers),
            cache: 'no-store' });
    } catch (e) {
        if (e.name === 'AbortError') throw e;
        throw new ApiError(0, 'connection', `cannot reach demd (${e.message})`);
    }
    if (!r.ok) {
        let code = `http_${r.status}`;
        let message = r.statusText || `HTTP ${r.status}`;
        let details;
        try {
            const j = await r.json();
            if (j && j.error) ({ code = code, message = message, details } = j.error);
        } catch (e) { /* not JSON */ }
        if (r.status === 401) showSignIn(!!token());
        throw new ApiError(r.status, code, message, details);
    }
    if (raw) return r;
    return r.json();
}

function showSignIn(hadToken) {
    const box = document.getElementById('signin');
    document.getElementById('signin-why').textContent = hadToken ?
        'demd refused the token of this tab. Enter the right one.' :
        'This demd needs a token.';
    box.hidden = false;
    document.getElementById('app').classList.add('locked');
    const input = document.getElementById('signin-token');
    if (document.activeElement !== input) input.focus();
}

function hideSignIn() {
    document.getElementById('signin').hidden = true;
    document.getElementById('app').classList.remove('locked');
}

function notice(msg, kind = 'error') {
    const n = document.getElementById('notice');
    if (!msg) { n.hidden = true; n.textContent = ''; return; }
    n.className = `notice notice-${kind}`;
    n.textContent = msg;
    n.hidden = false;
}

function errorText(e) {
    if (!(e instanceof ApiError)) return String(e && e.message || e);
    let t = `${e.message} (${e.code}${e.status ? `, HTTP ${e.status}` : ''})`;
    if (e.details && e.details.field) t += `: ${e.details.field}`;
    return t;
}

// Read a Server-Sent Events stream with fetch() (EventSource cannot send the token header).
// onEvent(name, data) per event; resolves when the stream closes.
async function readSse(path, onEvent, signal) {
    const r = await api(path, { raw: true, signal, headers: { Accept: 'text/event-stream' } });
    const reader = r.body.getReader();
    const dec = new TextDecoder();
    let buf = '';
    let name = '';
    let data = [];
    const line = (ln) => {
        if (ln === '') {
            if (data.length) onEvent(name || 'message', data.join('\n'));
            name = '';
            data = [];
            return;
        }
        if (ln[0] === ':') return;
        const c = ln.indexOf(':');
        const field = c < 0 ? ln : ln.slice(0, c);
        let value = c < 0 ? '' : ln.slice(c + 1);
        if (value[0] === ' ') value = value.slice(1);
        if (field === 'event') name = value;
        else if (field === 'data') data.push(value);
    };
    for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buf += dec.decode(value, { stream: true });
        for (;;) {
            const m = /\r\n|\r|\n/.exec(buf);
            if (!m) break;
            if (m[0] === '\r' && m.index === buf.length - 1) break; // a \n may follow
            line(buf.slice(0, m.index));
            buf = buf.slice(m.index + m[0].length);
        }
    }
    if (buf) line(buf);
    line('');
}

// Every page of a job's series after step `since` (-Infinity: from the start): ask again from
// the last step until an answer is empty.
async function fetchSeries(id, since, signal) {
    const out = {};
    let from = since;
    for (let page = 0; page < 100000; page++) {
        const q = new URLSearchParams({ fields: SERIES_FIELDS.filter((f) => f !== 'step').join(',') });
        if (Number.isFinite(from)) q.set('since', String(from));
        const cols = await api(`/v1/jobs/${encodeURIComponent(id)}/series?${q}`, { signal });
        const steps = cols.step || [];
        if (!steps.length) break;
        for (const [k, v] of Object.entries(cols)) {
            if (!Array.isArray(v)) continue;
            (out[k] = out[k] || []).push(...v);
        }
        const last = steps[steps.length - 1];
        if (!(last > from)) break;
        from = last;
    }
    return out;
}

// CSV (RFC 4180) to an array of rows.
function parseCsv(text) {
    const rows = [];
    let row = [];
    let f = '';
    let q = false;
    for (let i = 0; i < text.length; i++) {
        const c = text[i];
        if (q) {
            if (c === '"') {
                if (text[i + 1] === '"') { f += '"'; i++; } else q = false;
            } else f += c;
        } else if (c === '"') q = true;
        else if (c === ',') { row.push(f); f = ''; }
        else if (c === '\r' || c === '\n') {
            if (c === '\r' && text[i + 1] === '\n') i++;
            row.push(f); f = '';
            rows.push(row); row = [];
        } else f += c;
    }
    if (f !== '' || row.length) { row.push(f); rows.push(row); }
    return rows;
}

// ---------------------------------------------------------------------------------------------
// SVG plots

// A line of more samples than this is drawn through the extremes of each half-pixel column.
const MAX_VERTICES = 20000;

const PALETTE = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#17becf', '#8c564b',
    '#e377c2', '#7f7f7f', '#bcbd22'];

function niceStep(range, target) {
    const raw = range / Math.max(1, target);
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m < 1.5 ? 1 : m < 3 ? 2 : m < 7 ? 5 : 10) * p;
}

function linearTicks(lo, hi, target) {
    const step = niceStep(hi - lo, target);
    const ticks = [];
    const start = Math.ceil(lo / step - 1e-9) * step;
    for (let v = start; v <= hi + step * 1e-9; v += step) ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
    const dec = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
    const big = Math.max(Math.abs(lo), Math.abs(hi)) >= 1e6;
    return ticks.map((v) => ({ v, label: big ? (v === 0 ? '0' : expLabel(v, 2)) : v.toFixed(dec) }));
}

function decadeLabel(k) {
    if (k >= -2 && k <= 3) return String(Number(Math.pow(10, k).toPrecision(1)));
    return `1e${k}`;
}

function logTicks(lo, hi) {
    const k0 = Math.round(Math.log10(lo));
    const k1 = Math.round(Math.log10(hi));
    const n = k1 - k0;
    const every = n > 12 ? 3 : n > 7 ? 2 : 1;
    const major = [];
    const minor = [];
    for (let k = k0; k <= k1; k++) {
        if ((k - k0) % every === 0) major.push({ v: Math.pow(10, k), label: decadeLabel(k) });
        else minor.push(Math.pow(10, k));
        if (n <= 7 && k < k1) for (let m = 2; m <= 9; m++) minor.push(m * Math.pow(10, k));
    }
    return { major, minor };
}

function finite(a) { return a.filter((v) => typeof v === 'number' && Number.isFinite(v)); }

function extent(arrays, log) {
    let lo = Infinity;
    let hi = -Infinity;
    for (const a of arrays) {
        for (const v of a) {
            if (typeof v !== 'number' || !Number.isFinite(v)) continue;
            if (log && v <= 0) continue;
            if (v < lo) lo = v;
            if (v > hi) hi = v;
        }
    }
    return lo <= hi ? [lo, hi] : null;
}

function axisDomain(arrays, log, fixed, pad = 0.04) {
    if (fixed) return fixed;
    const e = extent(arrays, log);
    if (log) {
        if (!e) return [1e-10, 1];
        let k0 = Math.floor(Math.log10(e[0]) + 1e-9);
        let k1 = Math.ceil(Math.log10(e[1]) - 1e-9);
        if (k1 <= k0) k1 = k0 + 1;
        return [Math.pow(10, k0), Math.pow(10, k1)];
    }
    if (!e) return [0, 1];
    let [lo, hi] = e;
    if (hi === lo) {
        const d = Math.abs(lo) > 0 ? Math.abs(lo) * 1e-3 : 1;
        lo -= d;
        hi += d;
    } else {
        const d = (hi - lo) * pad;
        lo -= d;
        hi += d;
    }
    return [lo, hi];
}

// plot({name, title, xLabel, yLabel, xLog, yLog, xDomain, yDomain, yZero, width, height,
//       series: [{key, label, x, y, kind: 'line'|'dots'|'bars', color, dash, width}],
//       markers: [{x, stage, label}], hlines: [{y, label}], categories: [labels]}) -> <svg>
function plot(o) {
    const W = o.width || 640;
    const H = o.height || 360;
    const M = { l: 74, r: 18, t: o.title ? 34 : 14, b: 50 };
    const ph = H - M.t - M.b;
    const series = o.series || [];
    const xs = series.map((q) => q.x);
    const ys = series.map((q) => q.y);
    let xd = axisDomain(xs, o.xLog, o.xDomain, o.categories ? 0 : (o.xPad ?? 0));
    if (o.categories) xd = [-0.5, o.categories.length - 0.5];
    // fitY: the y range of the samples inside the x range only (a zoomed view)
    const yIn = o.fitY ? series.map((q) => q.y.filter((_, k) => q.x[k] >= xd[0] && q.x[k] <= xd[1])) : ys;
    let yd = axisDomain(yIn, o.yLog, o.yDomain, 0.06);
    if (o.yZero && !o.yLog && !o.yDomain) yd = [Math.min(0, yd[0]), Math.max(yd[1], 0)];
    let yt;
    let yMinor = [];
    if (o.yLog) ({ major: yt, minor: yMinor } = logTicks(yd[0], yd[1]));
    else yt = linearTicks(yd[0], yd[1], Math.max(3, Math.round(ph / 55)));
    // the left margin from the widest y tick label (12.5 px digits are about 7.4 px wide)
    M.l = Math.max(56, Math.ceil(Math.max(0, ...yt.map((q) => q.label.length)) * 7.4) + 36);
    const pw = W - M.l - M.r;
    const lx = (v) => (o.xLog ? Math.log10(v) : v);
    const ly = (v) => (o.yLog ? Math.log10(v) : v);
    const X = (v) => M.l + ((lx(v) - lx(xd[0])) / (lx(xd[1]) - lx(xd[0]))) * pw;
    const Y = (v) => {
        if (o.yLog && !(v > 0)) return M.t + ph;
        const y = M.t + ph - ((ly(v) - ly(yd[0])) / (ly(yd[1]) - ly(yd[0]))) * ph;
        return Math.min(M.t + ph + 2, Math.max(M.t - 2, y));
    };
    const r2 = (v) => Math.round(v * 100) / 100;

    const root = s('svg', { xmlns: SVGNS, class: 'plot', viewBox: `0 0 ${W} ${H}`,
        width: W, height: H, 'data-plot': o.name, 'data-x': o.xKey || null,
        'data-y': o.yKey || null, role: 'img', 'aria-label': o.title || o.name,
        preserveAspectRatio: 'xMidYMid meet' });
    const clipId = `clip-${o.name}-${Math.random().toString(36).slice(2, 8)}`;
    root.append(s('defs', {}, s('clipPath', { id: clipId },
        s('rect', { x: M.l, y: M.t - 3, width: pw, height: ph + 6 }))));
    if (o.title) root.append(s('text', { class: 'plot-title', x: M.l, y: 20, text: o.title }));
    root.append(s('rect', { class: 'plot-area', x: M.l, y: M.t, width: pw, height: ph, fill: '#fcfdfe' }));

    // grid and ticks
    const grid = s('g', { class: 'grid' });
    const axes = s('g', { class: 'axes' });
    let xt;
    if (o.categories) xt = o.categories.map((label, i) => ({ v: i, label }));
    else if (o.xLog) xt = logTicks(xd[0], xd[1]).major;
    else xt = linearTicks(xd[0], xd[1], Math.max(3, Math.round(pw / 95)));
    for (const t of xt) {
        const x = r2(X(t.v));
        if (x < M.l - 0.5 || x > M.l + pw + 0.5) continue;
        grid.append(s('line', { x1: x, x2: x, y1: M.t, y2: M.t + ph }));
        axes.append(s('line', { class: 'tick', x1: x, x2: x, y1: M.t + ph, y2: M.t + ph + 5 }));
        axes.append(s('text', { class: 'tick-label', x, y: M.t + ph + 19, 'text-anchor': 'middle',
            text: t.label }));
    }
    for (const v of yMinor) {
        const y = r2(Y(v));
        axes.append(s('line', { class: 'tick minor', x1: M.l - 3, x2: M.l, y1: y, y2: y }));
    }
    for (const t of yt) {
        const y = r2(Y(t.v));
        if (y < M.t - 0.5 || y > M.t + ph + 0.5) continue;
        grid.append(s('line', { x1: M.l, x2: M.l + pw, y1: y, y2: y }));
        axes.append(s('line', { class: 'tick', x1: M.l - 5, x2: M.l, y1: y, y2: y }));
        axes.append(s('text', { class: 'tick-label', x: M.l - 8, y: y + 4, 'text-anchor': 'end',
            text: t.label }));
    }
    root.append(grid);
    axes.append(s('line', { class: 'axis', x1: M.l, x2: M.l + pw, y1: M.t + ph, y2: M.t + ph }));
    axes.append(s('line', { class: 'axis', x1: M.l, x2: M.l, y1: M.t, y2: M.t + ph }));
    axes.append(s('text', { class: 'axis-label', x: M.l + pw / 2, y: H - 8,
        'text-anchor': 'middle', text: o.xLabel || '' }));
    axes.append(s('text', { class: 'axis-label', x: 0, y: 0, 'text-anchor': 'middle',
        transform: `translate(16 ${M.t + ph / 2}) rotate(-90)`, text: o.yLabel || '' }));
    root.append(axes);

    // horizontal reference lines (a stop threshold)
    for (const h of o.hlines || []) {
        if (o.yLog && !(h.y > 0)) continue;
        if (h.y < yd[0] || h.y > yd[1]) continue;
        const y = r2(Y(h.y));
        root.append(s('g', { class: 'hline' },
            s('line', { x1: M.l, x2: M.l + pw, y1: y, y2: y }),
            s('text', { x: h.anchor === 'end' ? M.l + pw - 4 : M.l + 4, y: y - 4,
                'text-anchor': h.anchor || 'start', text: h.label })));
    }

    // stage markers
    const mk = s('g', { class: 'stage-markers', 'data-markers': (o.markers || []).length });
    for (const m of o.markers || []) {
        const x = r2(X(m.x));
        if (!(x >= M.l - 0.5 && x <= M.l + pw + 0.5)) continue;
        if (m.line !== false) {
            mk.append(s('line', { class: 'stage-marker', 'data-stage': m.stage, x1: x, x2: x,
                y1: M.t, y2: M.t + ph }));
        }
        mk.append(s('text', { class: 'stage-label', x: x + 4, y: M.t + 13, text: m.label }));
    }
    root.append(mk);

    // data
    const data = s('g', { class: 'data', 'clip-path': `url(#${clipId})` });
    series.forEach((q, i) => {
        const color = q.color || PALETTE[i % PALETTE.length];
        const n = Math.min(q.x.length, q.y.length);
        if (q.kind === 'dots') {
            const g = s('g', { class: 'dots', 'data-series': q.key, 'data-points': n, fill: color });
            for (let k = 0; k < n; k++) {
                const c = s('circle', { cx: r2(X(q.x[k])), cy: r2(Y(q.y[k])), r: q.r || 4.5 });
                c.append(s('title', { text: `${q.label || q.key}: ${fmtNum(q.xv ? q.xv[k] : q.x[k])}, ${fmtNum(q.y[k])}` }));
                g.append(c);
            }
            data.append(g);
        } else if (q.kind === 'bars') {
            const g = s('g', { class: 'bars', 'data-series': q.key, 'data-points': n, fill: color,
                'fill-opacity': q.opacity ?? 0.75 });
            const bw = (q.barWidth || 0.8) * (pw / (xd[1] - xd[0]));
            const off = (q.offset || 0) * (pw / (xd[1] - xd[0]));
            for (let k = 0; k < n; k++) {
                const y0 = Y(Math.max(yd[0], 0));
                const y1 = Y(q.y[k]);
                const r = s('rect', { x: r2(X(q.x[k]) - bw / 2 + off), y: r2(Math.min(y0, y1)),
                    width: r2(bw), height: r2(Math.abs(y0 - y1)) });
                r.append(s('title', { text: `${q.label || q.key}: ${q.x[k]} → ${fmtNum(q.y[k])}` }));
                g.append(r);
            }
            data.append(g);
        } else {
            const pts = [];
            const px = (k) => (typeof q.x[k] === 'number' && Number.isFinite(q.x[k]) ? X(q.x[k]) : M.l);
            const py = (k) => (typeof q.y[k] === 'number' && Number.isFinite(q.y[k]) ? Y(q.y[k]) : M.t + ph);
            if (n <= MAX_VERTICES) {
                for (let k = 0; k < n; k++) pts.push(`${r2(px(k))},${r2(py(k))}`);
            } else {
                // one column of half a pixel: its first, lowest, highest and last sample
                let k = 0;
                while (k < n) {
                    const col = Math.floor(px(k) * 2);
                    let lo = k;
                    let hi = k;
                    let end = k;
                    while (end + 1 < n && Math.floor(px(end + 1) * 2) === col) {
                        end++;
                        if (py(end) > py(lo)) lo = end;
                        if (py(end) < py(hi)) hi = end;
                    }
                    for (const j of [...new Set([k, Math.min(lo, hi), Math.max(lo, hi), end])]) {
                        pts.push(`${r2(px(j))},${r2(py(j))}`);
                    }
                    k = end + 1;
                }
            }
            data.append(s('polyline', { class: 'line', 'data-series': q.key, 'data-points': n,
                'data-drawn': pts.length, points: pts.join(' '), fill: 'none', stroke: color,
                'stroke-width': q.width || 1.8, 'stroke-dasharray': q.dash || null,
                'stroke-linejoin': 'round' }));
        }
    });
    root.append(data);

    if (!series.some((q) => q.x.length)) {
        root.append(s('text', { class: 'empty', x: M.l + pw / 2, y: M.t + ph / 2,
            'text-anchor': 'middle', text: o.emptyText || 'no data yet' }));
    }

    // legend
    const shown = series.filter((q) => q.label && !q.noLegend);
    if (shown.length) {
        const lw = Math.max(...shown.map((q) => q.label.length)) * 7 + 44;
        const lh = shown.length * 18 + 8;
        const top = M.t + (o.markers && o.markers.length ? 22 : 10);
        const place = (c) => [c.includes('l') ? M.l + 10 : M.l + pw - lw - 10,
            c.includes('b') ? M.t + ph - lh - 10 : top];
        // the corner whose box covers the fewest drawn points, top right on a tie
        let corner = o.legend;
        if (!corner) {
            let best = Infinity;
            for (const c of ['tr', 'tl', 'br', 'bl']) {
                const [bx, by] = place(c);
                let hits = 0;
                const inBox = (px, py) => px >= bx - 6 && px <= bx + lw + 6 && py >= by - 6 && py <= by + lh + 6;
                for (const q of series) {
                    const n = Math.min(q.x.length, q.y.length);
                    const stride = Math.max(1, Math.floor(n / 2000));
                    const line = q.kind !== 'dots' && q.kind !== 'bars';
                    let prev = null;
                    for (let k = 0; k < n; k += stride) {
                        if (typeof q.x[k] !== 'number' || typeof q.y[k] !== 'number') continue;
                        const px = X(q.x[k]);
                        const py = Y(q.y[k]);
                        if (inBox(px, py)) hits += stride;
                        // a line also covers the box between its vertices
                        if (line && prev) {
                            for (let f = 0.125; f < 1; f += 0.125) {
                                if (inBox(prev[0] + (px - prev[0]) * f, prev[1] + (py - prev[1]) * f)) hits += stride;
                            }
                        }
                        prev = [px, py];
                    }
                }
                if (hits < best) { best = hits; corner = c; }
            }
        }
        const [lxp, lyp] = place(corner);
        const g = s('g', { class: 'legend', transform: `translate(${lxp} ${lyp})` });
        g.append(s('rect', { class: 'legend-box', x: 0, y: 0, width: lw, height: lh, rx: 4 }));
        shown.forEach((q, i) => {
            const color = q.color || PALETTE[series.indexOf(q) % PALETTE.length];
            const y = 14 + i * 18;
            if (q.kind === 'dots') g.append(s('circle', { cx: 17, cy: y - 4, r: 4.5, fill: color }));
            else if (q.kind === 'bars') {
                g.append(s('rect', { x: 9, y: y - 10, width: 16, height: 11, fill: color,
                    'fill-opacity': q.opacity ?? 0.75 }));
            } else {
                g.append(s('line', { x1: 6, x2: 28, y1: y - 4, y2: y - 4, stroke: color,
                    'stroke-width': (q.width || 1.8) + 0.4, 'stroke-dasharray': q.dash || null }));
            }
            g.append(s('text', { class: 'legend-label', x: 36, y, text: q.label }));
        });
        root.append(g);
    }
    return root;
}

// ---------------------------------------------------------------------------------------------
// Views. Each render returns nothing and registers its timers and streams in `view` so that a
// new route (or a sign-in) stops them.

let view = { abort: new AbortController(), timers: [] };

function newView() {
    view.abort.abort();
    for (const t of view.timers) clearTimeout(t);
    view = { abort: new AbortController(), timers: [] };
    return view;
}

function later(v, ms, fn) {
    if (v.abort.signal.aborted) return;
    v.timers.push(setTimeout(() => { if (!v.abort.signal.aborted) fn(); }, ms));
}

function app() { return document.getElementById('app'); }

function setTitle(t) { document.title = t ? `${t} · demd` : 'demd'; }

async function pollHealth(v) {
    try {
        const h = await (await fetch('/v1/health', { cache: 'no-store', signal: v.abort.signal })).json();
        const t = `demd ${h.version || ''} · ${h.status} · ${h.busy_workers ?? '?'}/${h.workers ?? '?'} workers busy · ${h.queued ?? 0} queued`;
        document.getElementById('health').textContent = t;
        document.getElementById('health').className = `health health-${h.status}`;
    } catch (e) {
        if (e.name === 'AbortError') return;
        document.getElementById('health').textContent = 'demd unreachable';
        document.getElementById('health').className = 'health health-down';
    }
    later(v, 5000, () => pollHealth(v));
}

// ----- job list at /

function renderHome(v) {
    setTitle('');
    const params = new URLSearchParams(location.search);
    const stateSel = el('select', { id: 'filter-state', 'aria-label': 'state' },
        ['', 'queued', 'running', 'succeeded', 'failed', 'cancelled'].map((st) =>
            el('option', { value: st, selected: params.get('state') === st }, st || 'any state')));
    const nameIn = el('input', { id: 'filter-name', type: 'search', placeholder: 'name prefix',
        value: params.get('name') || '' });
    const limitSel = el('select', { id: 'filter-limit', 'aria-label': 'how many' },
        ['25', '50', '100', '500'].map((n) =>
            el('option', { value: n, selected: (params.get('limit') || '50') === n }, `newest ${n}`)));
    const jobsBody = el('tbody');
    const jobsMore = el('p', { class: 'muted small' });
    const sweepsBody = el('tbody');
    const jobsTable = el('table', { class: 'list', id: 'jobs' },
        el('thead', {}, el('tr', {}, ['id', 'name', 'state', 'progress', 'created', 'started',
            'finished'].map((h) => el('th', {}, h)))), jobsBody);
    const sweepsTable = el('table', { class: 'list', id: 'sweeps' },
        el('thead', {}, el('tr', {}, ['id', 'name', 'state', 'jobs', 'parameters', 'created']
            .map((h) => el('th', {}, h)))), sweepsBody);
    put(app(), 
        el('section', { class: 'panel' },
            el('div', { class: 'section-head' }, el('h1', {}, 'Jobs'),
                el('form', { class: 'filters', onsubmit: (e) => { e.preventDefault(); refresh(); } },
                    stateSel, nameIn, limitSel)),
            jobsTable, jobsMore),
        el('section', { class: 'panel' }, el('h2', {}, 'Sweeps'), sweepsTable));

    const syncUrl = () => {
        const q = new URLSearchParams();
        if (stateSel.value) q.set('state', stateSel.value);
        if (nameIn.value) q.set('name', nameIn.value);
        if (limitSel.value !== '50') q.set('limit', limitSel.value);
        const qs = q.toString();
        history.replaceState(null, '', `/${qs ? `?${qs}` : ''}`);
    };
    const refresh = () => { syncUrl(); loadJobs(); };
    stateSel.addEventListener('change', refresh);
    limitSel.addEventListener('change', refresh);
    nameIn.addEventListener('input', refresh);

    let timer = null;
    let seq = 0;
    const loadJobs = async () => {
        const my = ++seq;
        if (timer) clearTimeout(timer);
        const q = new URLSearchParams({ limit: limitSel.value });
        if (stateSel.value) q.set('state', stateSel.value);
        if (nameIn.value) q.set('name', nameIn.value);
        try {
            const [jl, sl] = await Promise.all([
                api(`/v1/jobs?${q}`, { signal: v.abort.signal }),
                api('/v1/sweeps?limit=50', { signal: v.abort.signal })]);
            if (my !== seq) return;
            hideSignIn();
            notice('');
            fillJobs(jobsBody, jl.jobs || []);
            jobsMore.textContent = jl.next_cursor ?
                `Showing the newest ${(jl.jobs || []).length}; older jobs: dem-client list --cursor ${jl.next_cursor}` :
                `${(jl.jobs || []).length} job${(jl.jobs || []).length === 1 ? '' : 's'}`;
            fillSweeps(sweepsBody, sl.sweeps || []);
        } catch (e) {
            if (e.name === 'AbortError') return;
            if (e.status === 401) return; // signing in starts the view again
            notice(`Cannot list jobs: ${errorText(e)}`);
        }
        if (my === seq) {
            v.timers.push(timer = setTimeout(() => { if (!v.abort.signal.aborted) loadJobs(); }, 2000));
        }
    };
    loadJobs();
}

function fillJobs(tbody, jobs) {
    if (!jobs.length) {
        put(tbody, el('tr', {}, el('td', { colspan: 7, class: 'muted' },
            'No jobs. Submit one with dem-client submit SPEC or POST /v1/jobs.')));
        return;
    }
    put(tbody, ...jobs.map((j) => {
        const p = j.progress || {};
        const stage = p.stage ? ` · ${p.stage.name || p.stage.kind}` : '';
        const eta = j.state === 'running' && p.eta_seconds >= 0 ? ` · ETA ${fmtSeconds(p.eta_seconds)}` : '';
        return el('tr', { 'data-job': j.id, 'data-state': j.state },
            el('td', { class: 'mono' }, el('a', { href: `/jobs/${j.id}` }, j.id)),
            el('td', {}, el('a', { href: `/jobs/${j.id}` }, j.name || '(no name)'),
                j.sweep ? el('span', { class: 'muted small' }, ' · ',
                    el('a', { href: `/sweeps/${j.sweep}` }, 'sweep')) : null),
            el('td', {}, stateBadge(j.state, j.cancel_requested && !ENDED.has(j.state) ? '(cancelling)' : ''),
                j.error ? el('div', { class: 'small err', title: j.error.message }, j.error.code) : null),
            el('td', { class: 'progress-cell' }, progressBar(j),
                el('div', { class: 'small muted' },
                    p.step !== undefined ? `step ${fmtInt(p.step)}${stage}${eta}` : '')),
            el('td', { title: j.submitted_at }, fmtDate(j.submitted_at),
                el('div', { class: 'small muted' }, fmtAgo(j.submitted_at))),
            el('td', { title: j.started_at || '' }, fmtDate(j.started_at)),
            el('td', { title: j.finished_at || '' }, fmtDate(j.finished_at)));
    }));
}

function fmtParams(p) {
    if (!p) return '';
    return Object.entries(p).map(([k, v]) =>
        `${k} = ${Array.isArray(v) ? v.map((x) => JSON.stringify(x)).join(', ') : JSON.stringify(v)}`)
        .join('; ');
}

function fillSweeps(tbody, sweeps) {
    if (!sweeps.length) {
        put(tbody, el('tr', {}, el('td', { colspan: 6, class: 'muted' },
            'No sweeps. Make one with dem-client sweep SPEC --set PATH=V1,V2 or POST /v1/sweeps.')));
        return;
    }
    put(tbody, ...sweeps.map((w) => {
        const c = w.counts || {};
        const counts = ['succeeded', 'running', 'queued', 'failed', 'cancelled']
            .filter((k) => c[k]).map((k) => `${c[k]} ${k}`).join(', ');
        return el('tr', { 'data-sweep': w.id, 'data-state': w.state },
            el('td', { class: 'mono' }, el('a', { href: `/sweeps/${w.id}` }, w.id)),
            el('td', {}, el('a', { href: `/sweeps/${w.id}` }, w.name || '(no name)')),
            el('td', {}, stateBadge(w.state)),
            el('td', {}, `${w.size ?? '?'}`, el('div', { class: 'small muted' }, counts)),
            el('td', { class: 'small' }, fmtParams(w.parameters)),
            el('td', { title: w.created_at }, fmtDate(w.created_at)));
    }));
}

// ----- job page at /jobs/{id}

const SERIES_FIELDS = ['step', 'time', 'kinetic_energy', 'mean_height_normalised', 'stage'];

function renderJob(v, id) {
    setTitle(id);
    const st = {
        job: null, spec: null, cols: {}, lastStep: -Infinity, stageNames: {}, analysis: null,
        analysisTried: false, files: null, drawPending: false, ended: false,
    };
    const main = app();
    main.dataset.job = id;
    const head = el('section', { class: 'panel job-head' }, el('h1', {}, `Job ${id}`),
        el('p', { class: 'muted' }, 'Loading…'));
    const fig2 = el('section', { class: 'panel' },
        el('h2', {}, 'Relaxation ', el('span', { class: 'muted small' }, '(paper Fig. 2)')),
        el('div', { class: 'plots two', id: 'fig2' }));
    const results = el('section', { class: 'panel', id: 'results', hidden: true });
    const analysis = el('section', { class: 'panel', id: 'analysis' },
        el('h2', {}, 'Structure of the packing ', el('span', { class: 'muted small' },
            '(paper Figs. 3 and 4)')),
        el('p', { class: 'muted' }, 'The analyses appear when the job has written result.h5.'));
    const files = el('section', { class: 'panel', id: 'files' }, el('h2', {}, 'Files'),
        el('p', { class: 'muted' }, 'Loading…'));
    put(main, head, fig2, results, analysis, files);

    const drawHead = () => {
        const j = st.job;
        if (!j) return;
        main.dataset.state = j.state;
        setTitle(`${j.name || id} (${j.state})`);
        const p = j.progress || {};
        const canCancel = !ENDED.has(j.state) && !j.cancel_requested;
        const stage = p.stage ? `#${p.stage.index} ${p.stage.name || p.stage.kind}` +
            (p.stage.kind && p.stage.name && p.stage.kind !== p.stage.name ? ` (${p.stage.kind})` : '') +
            (p.stage.quantity ? `, ${p.stage.quantity} ${fmtNum(p.stage.value)}` : stageQuantity(p.stage)) : null;
        const facts = [
            ['state', stateBadge(j.state, j.cancel_requested && !ENDED.has(j.state) ? '(cancel requested)' : '')],
            ['step', p.step !== undefined ? fmtInt(p.step) : '—'],
            ['time', p.time !== undefined ? `${fmtNum(p.time)} √(d/g)` : '—'],
            ['kinetic energy / sphere', p.kinetic_energy !== undefined ? `${fmtNum(p.kinetic_energy, 3)} m g d` : '—'],
            ['mean height h/h₀', p.mean_height_normalised !== undefined ? fmtNum(p.mean_height_normalised, 6) : '—'],
            ['stage', stage || '—'],
            ['speed', p.steps_per_second ? `${fmtInt(Math.round(p.steps_per_second))} steps/s` : '—'],
            ['ETA', j.state === 'running' ? fmtSeconds(p.eta_seconds) : '—'],
            ['submitted', fmtDate(j.submitted_at)], ['started', fmtDate(j.started_at)],
            ['finished', fmtDate(j.finished_at)], ['attempts', j.attempts ?? '—'],
            ['priority', j.priority ?? 0], ['stop reason', j.stop_reason || '—'],
        ];
        if (j.sweep) {
            facts.push(['sweep', el('a', { href: `/sweeps/${j.sweep}` }, j.sweep)]);
            facts.push(['point', fmtParams(j.parameters)]);
        }
        put(head, 
            el('div', { class: 'section-head' },
                el('div', {}, el('h1', {}, j.name || '(no name)'),
                    el('div', { class: 'mono muted' }, `job ${j.id}`)),
                canCancel ? el('button', { id: 'cancel', class: 'danger', type: 'button',
                    onclick: () => cancelJob(v, st, id) }, 'Cancel job') : null),
            el('div', { class: 'job-progress' }, progressBar(j)),
            el('dl', { class: 'facts' }, facts.map(([k, val]) =>
                el('div', {}, el('dt', {}, k), el('dd', {}, val)))),
            j.error ? el('div', { class: 'error-box' }, el('strong', {}, j.error.code), ': ',
                j.error.message) : null);
    };

    const scheduleDraw = () => {
        if (st.drawPending) return;
        st.drawPending = true;
        later(v, 250, () => { st.drawPending = false; drawFig2(); });
    };

    const stageName = (k) => {
        const sum = st.job && st.job.summary && st.job.summary.stages;
        if (sum && sum[k]) return sum[k].name || sum[k].kind;
        if (st.stageNames[k]) return st.stageNames[k];
        const prot = st.spec && st.spec.protocol;
        if (prot && prot[k]) return prot[k].name || prot[k].kind;
        return `stage ${k}`;
    };

    const drawFig2 = () => {
        const c = st.cols;
        const t = c.time || [];
        const stg = c.stage || [];
        const markers = [];
        for (let i = 1; i < stg.length; i++) {
            if (stg[i] !== stg[i - 1]) markers.push({ x: t[i], stage: stg[i], label: stageName(stg[i]) });
        }
        if (markers.length && t.length) markers.unshift({ x: t[0], stage: stg[0], label: stageName(stg[0]), line: false });
        const xDomain = t.length ? [Math.min(0, t[0]), Math.max(t[t.length - 1], 1e-9)] : [0, 1];
        const stop = st.spec && st.spec.run && st.spec.run.stop;
        const thr = stop && typeof stop.kinetic_energy_per_sphere === 'number' ? stop.kinetic_energy_per_sphere : null;
        const n = (c.step || []).length;
        main.dataset.samples = n;
        const ke = plot({ name: 'kinetic_energy', title: 'Kinetic energy per mobile sphere',
            xKey: 'time', yKey: 'kinetic_energy', xLabel: 'time t  [√(d/g)]',
            yLabel: 'E_k / N  [m g d]', yLog: true, xDomain, markers,
            hlines: thr ? [{ y: thr, label: `stop at ${expLabel(thr, 2)}` }] : [],
            series: [{ key: 'kinetic_energy', label: `E_k per sphere (${n} samples)`, x: t,
                y: c.kinetic_energy || [], color: '#1f77b4' }],
            emptyText: st.job && st.job.state === 'queued' ? 'queued: no samples yet' : 'no samples yet' });
        const mh = plot({ name: 'mean_height', title: 'Normalised mean height of the mobile spheres',
            xKey: 'time', yKey: 'mean_height_normalised', xLabel: 'time t  [√(d/g)]',
            yLabel: 'h / h₀', xDomain, markers,
            hlines: n ? [{ y: 1, label: 'h₀ (input)' }] : [],
            series: [{ key: 'mean_height_normalised', label: `h/h₀ (${n} samples)`, x: t,
                y: c.mean_height_normalised || [], color: '#d62728' }],
            emptyText: 'no samples yet' });
        put(document.getElementById('fig2'), el('figure', {}, ke), el('figure', {}, mh));
    };

    const addCols = (cols) => {
        const steps = cols.step || [];
        let from = 0;
        while (from < steps.length && !(steps[from] > st.lastStep)) from++;
        if (from >= steps.length) return;
        const n = steps.length;
        for (const k of SERIES_FIELDS) {
            const src = cols[k];
            const dst = st.cols[k] || (st.cols[k] = []);
            for (let i = from; i < n; i++) dst.push(src ? src[i] : null);
        }
        st.lastStep = steps[n - 1];
        scheduleDraw();
    };

    const noteStage = (p) => {
        if (p && p.stage && typeof p.stage.index === 'number') {
            st.stageNames[p.stage.index] = p.stage.name || p.stage.kind;
        }
    };

    const loadEnded = async () => {
        if (!st.analysisTried) {
            st.analysisTried = true;
            try {
                st.analysis = await api(`/v1/jobs/${encodeURIComponent(id)}/analysis`, { signal: v.abort.signal });
            } catch (e) {
                if (e.name === 'AbortError') return;
                st.analysis = null;
                st.analysisError = e;
            }
            drawAnalysis(analysis, st);
        }
        drawResults(results, st);
    };

    const loadFiles = async () => {
        try {
            const f = await api(`/v1/jobs/${encodeURIComponent(id)}/files`, { signal: v.abort.signal });
            drawFiles(files, id, f.files || []);
        } catch (e) {
            if (e.name === 'AbortError') return;
            put(files, el('h2', {}, 'Files'), el('p', { class: 'err' }, errorText(e)));
        }
    };

    const loadSpec = async () => {
        try {
            const r = await api(`/v1/jobs/${encodeURIComponent(id)}/files/spec.json`, { raw: true, signal: v.abort.signal });
            st.spec = await r.json();
            scheduleDraw();
            drawResults(results, st);
        } catch (e) { /* the spec is optional: stage names and the threshold */ }
    };

    const onJob = (j) => {
        const wasEnded = st.ended;
        st.job = j;
        if (j.deleted) notice(`Job ${id} was deleted (it was ${j.state}).`, 'warn');
        noteStage(j.progress);
        st.ended = ENDED.has(j.state);
        drawHead();
        if (st.ended && !wasEnded) { loadEnded(); loadFiles(); scheduleDraw(); }
    };
    // the files of a running job change (series.csv grows, checkpoints come and go)
    const refreshFiles = () => {
        if (st.job && !ENDED.has(st.job.state)) loadFiles();
        if (!st.job || !ENDED.has(st.job.state)) later(v, 5000, refreshFiles);
    };
    later(v, 5000, refreshFiles);

    // Live: the event stream first (so no sample falls between the first fetch and the
    // stream), the series fetched while its first events wait, then the events applied in order.
    const live = async () => {
        let backoff = 1000;
        let first = true;
        while (!v.abort.signal.aborted) {
            let queued = [];
            let ready = false;
            let sawEnd = false;
            const handle = (name, data) => {
                let obj;
                try { obj = JSON.parse(data); } catch (e) { return; }
                if (name === 'series') addCols(obj);
                else if (name === 'state' || name === 'progress' || name === 'end') {
                    if (obj && obj.id) onJob(obj);
                    if (name === 'end') {
                        sawEnd = true;
                        // the samples after the last event, if any
                        fetchSeries(id, st.lastStep, v.abort.signal)
                            .then(addCols).catch(() => {});
                    }
                }
            };
            const onEvent = (name, data) => { if (ready) handle(name, data); else queued.push([name, data]); };
            const stream = readSse(`/v1/jobs/${encodeURIComponent(id)}/events`, onEvent, v.abort.signal);
            try {
                const [j, cols] = await Promise.all([
                    api(`/v1/jobs/${encodeURIComponent(id)}`, { signal: v.abort.signal }),
                    fetchSeries(id, st.lastStep, v.abort.signal)]);
                hideSignIn();
                if (first) { loadSpec(); loadFiles(); }
                first = false;
                onJob(j);
                addCols(cols);
                scheduleDraw();
                ready = true;
                for (const [n, d] of queued) handle(n, d);
                queued = [];
                await stream;
                backoff = 1000;
            } catch (e) {
                ready = true;
                stream.catch(() => {});
                if (e.name === 'AbortError') return;
                if (e.status === 404) {
                    put(main, el('section', { class: 'panel' }, el('h1', {}, 'No such job'),
                        el('p', {}, `demd has no job ${id} (${errorText(e)}).`),
                        el('p', {}, el('a', { href: '/' }, '← all jobs'))));
                    return;
                }
                if (e.status === 401) return; // the sign-in form restarts the view
                notice(`Live updates interrupted: ${errorText(e)}; retrying`, 'warn');
            }
            if (sawEnd || (st.job && ENDED.has(st.job.state))) { notice(''); return; }
            await new Promise((r) => later(v, backoff, r));
            backoff = Math.min(backoff * 2, 15000);
        }
    };
    drawFig2();
    live();
}

function stageQuantity(stage) {
    const parts = [];
    for (const k of ['angle', 'strain', 'stress', 'tap']) {
        if (typeof stage[k] === 'number') {
            const unit = k === 'angle' ? '°' : k === 'stress' ? ' m g/d²' : '';
            parts.push(`${k} ${fmtNum(stage[k])}${unit}`);
        }
    }
    return parts.length ? `, ${parts.join(', ')}` : '';
}

async function cancelJob(v, st, id) {
    if (!confirm(`Cancel job ${id}?`)) return;
    const b = document.getElementById('cancel');
    if (b) { b.disabled = true; b.textContent = 'Cancelling…'; }
    try {
        await api(`/v1/jobs/${encodeURIComponent(id)}/cancel`, { method: 'POST', signal: v.abort.signal });
        notice(`Job ${id}: cancel requested.`, 'info');
    } catch (e) {
        if (e.name === 'AbortError') return;
        notice(`Cannot cancel: ${errorText(e)}`);
        if (b) { b.disabled = false; b.textContent = 'Cancel job'; }
    }
}

function drawResults(sec, st) {
    const sm = st.job && st.job.summary;
    if (!sm) { sec.hidden = true; return; }
    sec.hidden = false;
    const a = sm.analysis || {};
    const rows = [
        ['steps', fmtInt(sm.steps)], ['simulated time', `${fmtNum(sm.time)} √(d/g)`],
        ['stop', `${sm.stop_reason || '—'}${sm.stop_message && sm.stop_message !== sm.stop_reason ? ` (${sm.stop_message})` : ''}`],
        ['spheres', `${fmtInt(sm.spheres)} (${fmtInt(sm.mobile)} mobile, ${fmtInt(sm.fixed)} fixed)`],
        ['dt', `${fmtNum(sm.dt)} √(d/g)`],
        ['final h/h₀', fmtNum(sm.final_mean_height_normalised, 6)],
        ['largest h/h₀', fmtNum(sm.max_mean_height_normalised, 6)],
        ['mean displacement', `${fmtNum(sm.mean_displacement)} d (largest ${fmtNum(sm.max_displacement)} d)`],
        ['contacts per mobile sphere', fmtNum(sm.contact_number_mobile)],
        ['contacts per interior sphere', fmtNum(a.contact_number_interior)],
        ['packing fraction', a.packing_fraction_initial !== undefined ?
            `${fmtNum(a.packing_fraction_initial)} → ${fmtNum(a.packing_fraction_final)} (interior)` : '—'],
        ['jump of n_t at d', a.neighbour_jump_initial !== undefined ?
            `${fmtNum(a.neighbour_jump_initial, 3)} → ${fmtNum(a.neighbour_jump_final, 3)}` : '—'],
        ['g(r) peaks', Array.isArray(a.g_peaks) ? `${a.g_peaks.map((x) => fmtNum(x, 4)).join(', ')} d` : '—'],
        ['pressure', a.pressure !== undefined ? `${fmtNum(a.pressure)} m g/d² (q ${fmtNum(a.deviatoric_q)})` : '—'],
        ['wall time', `${fmtSeconds(sm.wall_seconds)} (${fmtInt(Math.round(sm.steps_per_second || 0))} steps/s, ${sm.threads ?? '?'} thread${sm.threads === 1 ? '' : 's'}${sm.isa ? `, ${sm.isa}` : ''})`],
        ['engine', sm.engine_version || '—'],
    ];
    if (sm.error) rows.push(['error', `${sm.error.code}: ${sm.error.message}`]);
    const stages = Array.isArray(sm.stages) ? sm.stages : [];
    put(sec, el('h2', {}, 'Results'),
        el('dl', { class: 'facts wide' }, rows.map(([k, val]) =>
            el('div', {}, el('dt', {}, k), el('dd', {}, val)))),
        stages.length ? el('table', { class: 'list stages' },
            el('thead', {}, el('tr', {}, ['#', 'stage', 'kind', 'steps', 'stop', 'outcome']
                .map((h) => el('th', {}, h)))),
            el('tbody', {}, stages.map((g, k) => el('tr', {},
                el('td', {}, k), el('td', {}, g.name || ''), el('td', {}, g.kind),
                el('td', {}, `${fmtInt(g.start_step)} – ${fmtInt(g.end_step)}`),
                el('td', {}, g.stop_reason || '—'), el('td', { class: 'small' }, stageOutcome(g)))))) : null);
}

function stageOutcome(g) {
    const o = [];
    if (g.mean_displacement !== undefined) o.push(`mean displacement ${fmtNum(g.mean_displacement)} d`);
    if (g.kind === 'tilt') {
        o.push(g.avalanche_angle !== null && g.avalanche_angle !== undefined ?
            `avalanche at ${fmtNum(g.avalanche_angle)}°` : 'no avalanche');
        if (Array.isArray(g.precursors)) o.push(`${g.precursors.length} precursors`);
        if (g.final_angle !== undefined) o.push(`final angle ${fmtNum(g.final_angle)}°`);
    }
    if (g.kind === 'compress') {
        if (g.final_strain !== undefined) o.push(`strain ${fmtNum(g.final_strain)}`);
        if (g.final_stress !== undefined) o.push(`stress ${fmtNum(g.final_stress)} m g/d²`);
        if (g.tangent_modulus !== undefined && g.tangent_modulus !== null) o.push(`modulus ${fmtNum(g.tangent_modulus)} m g/d²`);
        if (g.residual_strain !== undefined && g.residual_strain !== null) o.push(`residual strain ${fmtNum(g.residual_strain)}`);
    }
    if (g.kind === 'tap' && Array.isArray(g.taps) && g.taps.length) {
        const last = g.taps[g.taps.length - 1];
        o.push(`${g.taps.length} taps, packing fraction ${fmtNum(last.packing_fraction)}, contacts ${fmtNum(last.contact_number)}`);
    }
    return o.join(' · ');
}

function drawAnalysis(sec, st) {
    const a = st.analysis;
    const headEl = el('h2', {}, 'Structure of the packing ', el('span', { class: 'muted small' },
        '(paper Figs. 3 and 4: the input packing against the relaxed one)'));
    if (!a) {
        const e = st.analysisError;
        put(sec, headEl, el('p', { class: 'muted' }, e && e.status === 404 ?
            'No analyses: this job wrote no result.h5.' :
            `The analyses cannot be read${e ? `: ${errorText(e)}` : ''}.`));
        return;
    }
    const figs = [];
    const initial = { label: 'initial (input packing)', color: '#7f7f7f', dash: '6 4', width: 1.8 };
    const relaxed = { label: 'relaxed', color: '#d62728', width: 1.8 };
    const nb = a.neighbours;
    if (nb && nb.r) {
        figs.push(plot({ name: 'neighbours', title: 'Neighbours within r: n_t(r)  (Fig. 3)',
            xKey: 'r', yKey: 'n_t', xLabel: 'distance r  [d]', yLabel: 'n_t(r)  (centres within r)',
            xDomain: [0, nb.r[nb.r.length - 1]], yZero: true,
            series: [{ key: 'initial', x: nb.r, y: nb.initial, ...initial },
                { key: 'final', x: nb.r, y: nb.final, ...relaxed }] }));
    }
    if (nb && nb.r) {
        figs.push(plot({ name: 'neighbours_contact', title: 'n_t(r) near contact: the jump at r = d',
            xKey: 'r', yKey: 'n_t', xLabel: 'distance r  [d]', yLabel: 'n_t(r)  (centres within r)',
            xDomain: [0.9, 1.2], fitY: true, yZero: true,
            series: [{ key: 'initial', x: nb.r, y: nb.initial, ...initial },
                { key: 'final', x: nb.r, y: nb.final, ...relaxed }] }));
    }
    const g = a.rdf;
    if (g && g.r) {
        const peaks = (g.peaks || []).filter((p) => p > 0);
        figs.push(plot({ name: 'rdf', title: 'Radial distribution function g(r)  (Fig. 4)',
            xKey: 'r', yKey: 'g', xLabel: 'distance r  [d]', yLabel: 'g(r)',
            xDomain: [0, g.r[g.r.length - 1] + (g.r.length > 1 ? (g.r[1] - g.r[0]) / 2 : 0)], yZero: true,
            series: [{ key: 'initial', x: g.r, y: g.initial, ...initial },
                { key: 'final', x: g.r, y: g.final, ...relaxed,
                    label: peaks.length ? `relaxed (peaks at ${peaks.map((p) => fmtNum(p, 4)).join(', ')} d)` : relaxed.label }] }));
    }
    if (g && g.r) {
        figs.push(plot({ name: 'rdf_split', title: 'g(r) beyond contact: the split second peak',
            xKey: 'r', yKey: 'g', xLabel: 'distance r  [d]', yLabel: 'g(r)',
            xDomain: [1.2, 2.6], fitY: true, yZero: true,
            hlines: [{ y: 1, label: '' }],
            series: [{ key: 'initial', x: g.r, y: g.initial, ...initial },
                { key: 'final', x: g.r, y: g.final, ...relaxed }] }));
    }
    const c = a.coordination;
    if (c && c.histogram_mobile) {
        const hm = c.histogram_mobile;
        const hi = c.histogram_interior || [];
        let last = 0;
        hm.forEach((v, i) => { if (v > 0 || (hi[i] || 0) > 0) last = i; });
        const n = Math.max(last + 2, 8);
        const ks = Array.from({ length: n }, (_, i) => i);
        const sum = (h) => h.reduce((x, y) => x + y, 0) || 1;
        const sm = sum(hm);
        const si = sum(hi);
        figs.push(plot({ name: 'coordination', title: 'Contacts per sphere, relaxed packing',
            xKey: 'contacts', yKey: 'fraction', xLabel: 'sphere-sphere contacts z',
            yLabel: 'fraction of spheres', categories: ks.map(String), yZero: true, legend: 'tr',
            series: [
                { key: 'mobile', kind: 'bars', x: ks, y: ks.map((k) => (hm[k] || 0) / sm), barWidth: 0.4, offset: -0.2,
                    label: `mobile (mean ${fmtNum(c.mean_mobile, 3)})`, color: '#1f77b4' },
                { key: 'interior', kind: 'bars', x: ks, y: ks.map((k) => (hi[k] || 0) / si), barWidth: 0.4, offset: 0.2,
                    label: `interior (mean ${fmtNum(c.mean_interior, 3)})`, color: '#ff7f0e' }] }));
    }
    const f = a.force_distribution;
    if (f && f.x) {
        figs.push(plot({ name: 'force_distribution', title: 'Normal force distribution, interior contacts',
            xKey: 'f', yKey: 'P', xLabel: 'f / <f>', yLabel: 'P(f / <f>)', yZero: true,
            xDomain: [0, 5],
            series: [{ key: 'p', x: f.x, y: f.p, color: '#2ca02c',
                label: `<f> = ${fmtNum(f.mean, 4)} m g` }] }));
    }
    const pf = a.packing_fraction;
    put(sec, headEl,
        pf ? el('p', {}, `Packing fraction of the interior: ${fmtNum(pf.initial)} initial, ${fmtNum(pf.final)} relaxed.`) : null,
        el('div', { class: 'plots two' }, figs.map((x) => el('figure', {}, x))));
}

function drawFiles(sec, id, list) {
    if (!list.length) {
        put(sec, el('h2', {}, 'Files'), el('p', { class: 'muted' }, 'No files yet.'));
        return;
    }
    put(sec, el('h2', {}, 'Files'),
        el('table', { class: 'list files' },
            el('thead', {}, el('tr', {}, ['file', 'size', 'modified', 'sha256'].map((h) => el('th', {}, h)))),
            el('tbody', {}, list.map((f) => {
                const href = `/v1/jobs/${encodeURIComponent(id)}/files/${encodeURIComponent(f.name)}`;
                return el('tr', { 'data-file': f.name },
                    el('td', {}, el('a', { href, download: f.name, class: 'download',
                        onclick: (e) => download(e, href, f.name) }, f.name)),
                    el('td', {}, fmtBytes(f.size)), el('td', {}, fmtDate(f.modified_at)),
                    el('td', { class: 'mono small', title: f.sha256 }, f.sha256 ? `${f.sha256.slice(0, 16)}…` : ''));
            }))),
        el('p', { class: 'muted small' }, `dem-client fetch ${id} -o DIR downloads them all and checks the sha256.`));
}

// A plain link works without a token; with one, fetch with the header and save via a Blob URL.
async function download(e, href, name) {
    if (!token() && !memoryToken) return;
    e.preventDefault();
    try {
        const r = await api(href, { raw: true });
        const blob = await r.blob();
        const url = URL.createObjectURL(blob);
        const a = el('a', { href: url, download: name });
        document.body.append(a);
        a.click();
        a.remove();
        setTimeout(() => URL.revokeObjectURL(url), 60000);
    } catch (err) {
        notice(`Cannot download ${name}: ${errorText(err)}`);
    }
}

// ----- sweep page at /sweeps/{id}

const NOT_OUTPUTS = new Set(['id', 'state', 'stop_reason']);

function renderSweep(v, id) {
    setTitle(id);
    const params = new URLSearchParams(location.search);
    const st = { sweep: null, rows: [], header: [], x: params.get('x'), y: params.get('y') };
    const head = el('section', { class: 'panel' });
    const plotSec = el('section', { class: 'panel', id: 'sweep-plot' });
    const tableSec = el('section', { class: 'panel', id: 'sweep-table' });
    put(app(), head, plotSec, tableSec);
    app().dataset.sweep = id;

    const xSel = el('select', { id: 'sweep-x', 'aria-label': 'parameter' });
    const ySel = el('select', { id: 'sweep-y', 'aria-label': 'output' });
    const plotBox = el('div', { class: 'plots one' });
    const onSel = () => {
        st.x = xSel.value;
        st.y = ySel.value;
        const q = new URLSearchParams({ x: st.x, y: st.y });
        history.replaceState(null, '', `/sweeps/${id}?${q}`);
        drawPlot();
    };
    xSel.addEventListener('change', onSel);
    ySel.addEventListener('change', onSel);
    put(plotSec, el('div', { class: 'section-head' }, el('h2', {}, 'Output against parameter'),
        el('div', { class: 'filters' }, el('label', {}, 'plot ', ySel), el('label', {}, ' against ', xSel))),
    plotBox);

    const paramCols = () => Object.keys((st.sweep && st.sweep.parameters) || {}).filter((p) => st.header.includes(p));
    const num = (t) => (t === '' || t === undefined ? NaN : Number(t));
    const outputCols = () => st.header.filter((h) => !NOT_OUTPUTS.has(h) && !paramCols().includes(h) &&
        st.rows.some((r) => Number.isFinite(num(r[h]))));

    const fillSelects = () => {
        const pc = paramCols();
        const oc = outputCols();
        if (!st.x || !pc.includes(st.x)) st.x = pc[0] || '';
        if (!st.y || !oc.includes(st.y)) {
            st.y = ['packing_fraction', 'contact_number', 'final_mean_height', 'avalanche_angle', 'steps']
                .find((k) => oc.includes(k)) || oc[0] || '';
        }
        const same = (sel, list) => sel.options.length === list.length && list.every((k, i) => sel.options[i].value === k);
        if (!same(xSel, pc)) put(xSel, ...pc.map((k) => el('option', { value: k }, k)));
        if (!same(ySel, oc)) put(ySel, ...oc.map((k) => el('option', { value: k }, k)));
        xSel.value = st.x;
        ySel.value = st.y;
    };

    const drawPlot = () => {
        if (!st.x || !st.y) {
            put(plotBox, el('p', { class: 'muted' }, 'No output column has numbers yet (the jobs have not finished).'));
            return;
        }
        const others = paramCols().filter((p) => p !== st.x);
        const xsRaw = st.rows.map((r) => r[st.x]);
        const numeric = xsRaw.every((t) => Number.isFinite(num(t)));
        const cats = numeric ? null : [...new Set(xsRaw)];
        const groups = new Map();
        for (const r of st.rows) {
            const y = num(r[st.y]);
            if (!Number.isFinite(y)) continue;
            const key = others.map((p) => `${p}=${r[p]}`).join(', ') || 'all';
            if (!groups.has(key)) groups.set(key, []);
            groups.get(key).push([numeric ? num(r[st.x]) : cats.indexOf(r[st.x]), y, r[st.x]]);
        }
        const series = [];
        let i = 0;
        for (const [key, pts] of groups) {
            pts.sort((a, b) => a[0] - b[0]);
            const color = PALETTE[i++ % PALETTE.length];
            const label = key === 'all' ? `${st.y} (${pts.length} jobs)` : key;
            series.push({ key, kind: 'line', x: pts.map((p) => p[0]), y: pts.map((p) => p[1]), color, noLegend: true, width: 1.4 });
            series.push({ key, kind: 'dots', x: pts.map((p) => p[0]), y: pts.map((p) => p[1]), xv: pts.map((p) => p[2]), color, label });
        }
        put(plotBox, el('figure', {}, plot({ name: 'sweep', xKey: st.x, yKey: st.y,
            title: `${st.y} against ${st.x}`, width: 900, height: 420,
            xLabel: `${st.x}${unitOf(st.x)}`, yLabel: `${st.y}${unitOf(st.y)}`, categories: cats,
            xPad: 0.06, series, emptyText: 'no finished job yet' })));
    };

    const drawHead = () => {
        const w = st.sweep;
        const c = w.counts || {};
        setTitle(`${w.name || id} (${w.state})`);
        app().dataset.state = w.state;
        put(head, 
            el('div', { class: 'section-head' }, el('div', {}, el('h1', {}, w.name || '(no name)'),
                el('div', { class: 'mono muted' }, `sweep ${w.id}`)),
            el('a', { class: 'button', href: `/v1/sweeps/${id}/table.csv`, download: `${id}.csv`,
                onclick: (e) => download(e, `/v1/sweeps/${id}/table.csv`, `${id}.csv`) }, 'Download table.csv')),
            el('dl', { class: 'facts' },
                [['state', stateBadge(w.state)], ['mode', w.mode], ['jobs', w.size],
                    ['done', ['succeeded', 'failed', 'cancelled', 'running', 'queued'].filter((k) => c[k]).map((k) => `${c[k]} ${k}`).join(', ') || '—'],
                    ['created', fmtDate(w.created_at)], ['priority', w.priority ?? 0],
                    ['parameters', fmtParams(w.parameters)]]
                    .map(([k, val]) => el('div', {}, el('dt', {}, k), el('dd', {}, val)))));
    };

    const drawTable = () => {
        const h = st.header;
        put(tableSec, el('h2', {}, 'Table ', el('span', { class: 'muted small' }, '(table.csv: one row per job)')),
            el('div', { class: 'scroll' }, el('table', { class: 'list csv', id: 'sweep-csv', 'data-rows': st.rows.length },
                el('thead', {}, el('tr', {}, h.map((k) => el('th', { class: paramCols().includes(k) ? 'param' : null }, k)))),
                el('tbody', {}, st.rows.map((r) => el('tr', { 'data-job': r.id }, h.map((k) => {
                    const t = r[k];
                    if (k === 'id') return el('td', { class: 'mono' }, el('a', { href: `/jobs/${t}` }, t));
                    if (k === 'state') return el('td', {}, stateBadge(t));
                    const n = num(t);
                    return el('td', { class: Number.isFinite(n) ? 'num' : null, title: t }, Number.isFinite(n) ? fmtNum(n, 6) : t);
                })))))));
    };

    const load = async () => {
        try {
            const [w, r] = await Promise.all([
                api(`/v1/sweeps/${encodeURIComponent(id)}`, { signal: v.abort.signal }),
                api(`/v1/sweeps/${encodeURIComponent(id)}/table.csv`, { raw: true, signal: v.abort.signal })]);
            const text = await r.text();
            hideSignIn();
            notice('');
            st.sweep = w;
            const rows = parseCsv(text).filter((x) => x.length > 1 || (x[0] || '') !== '');
            st.header = rows[0] || [];
            st.rows = rows.slice(1).map((x) => Object.fromEntries(st.header.map((k, i) => [k, x[i] ?? ''])));
            drawHead();
            fillSelects();
            drawPlot();
            drawTable();
            if (!ENDED.has(w.state)) later(v, 2000, load);
        } catch (e) {
            if (e.name === 'AbortError') return;
            if (e.status === 404) {
                put(app(), el('section', { class: 'panel' }, el('h1', {}, 'No such sweep'),
                    el('p', {}, `demd has no sweep ${id} (${errorText(e)}).`), el('p', {}, el('a', { href: '/' }, '← all jobs'))));
                return;
            }
            if (e.status === 401) return;
            notice(`Cannot read the sweep: ${errorText(e)}; retrying`, 'warn');
            later(v, 3000, load);
        }
    };
    load();
}

function unitOf(col) {
    const u = {
        final_mean_height: ' [d]', pressure: ' [m g/d²]', final_stress: ' [m g/d²]',
        tangent_modulus: ' [m g/d²]', avalanche_angle: ' [°]', 'model.kn': ' [m g/d^(3/2)]',
        'run.dt': ' [√(d/g)]',
    };
    const base = col.includes('.') && !col.startsWith('model.') && !col.startsWith('run.') ? col.split('.').pop() : col;
    return u[col] || u[base] || '';
}

// ---------------------------------------------------------------------------------------------
// Router

function route() {
    const v = newView();
    hideSignIn();
    notice('');
    const main = app();
    delete main.dataset.job;
    delete main.dataset.sweep;
    delete main.dataset.state;
    delete main.dataset.samples;
    const path = location.pathname.replace(/\/+$/, '') || '/';
    let m;
    if (path === '/' || path === '/dashboard' || path === '/dashboard/index.html') renderHome(v);
    else if ((m = /^\/jobs\/([^/]+)$/.exec(path))) renderJob(v, decodeURIComponent(m[1]));
    else if ((m = /^\/sweeps\/([^/]+)$/.exec(path))) renderSweep(v, decodeURIComponent(m[1]));
    else {
        put(main, el('section', { class: 'panel' }, el('h1', {}, 'Not found'),
            el('p', {}, `Nothing at ${location.pathname}. `, el('a', { href: '/' }, 'All jobs'))));
    }
    pollHealth(v);
}

function takeHashToken() {
    const m = /(?:^#|&)token=([^&]*)/.exec(location.hash);
    if (!m) return;
    setToken(decodeURIComponent(m[1]));
    const rest = location.hash.slice(1).split('&').filter((p) => !p.startsWith('token=')).join('&');
    history.replaceState(null, '', location.pathname + location.search + (rest ? `#${rest}` : ''));
}

function start() {
    takeHashToken();
    document.getElementById('signout').hidden = !token();
    document.getElementById('signin-form').addEventListener('submit', (e) => {
        e.preventDefault();
        const input = document.getElementById('signin-token');
        setToken(input.value.trim());
        input.value = '';
        route();
    });
    document.getElementById('signout').addEventListener('click', () => { setToken(''); memoryToken = ''; route(); });
    window.addEventListener('hashchange', () => { if (/token=/.test(location.hash)) { takeHashToken(); route(); } });
    route();
}

if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', start);
else start();
