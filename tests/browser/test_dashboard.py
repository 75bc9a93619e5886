#!/usr/bin/python3
"""The dashboard that demd serves (server/dashboard/), in a real headless browser.

Starts demd (DEMD_BIN, with DEM_WORKER_BIN) on free ports in a temporary data folder, runs the
2,500-sphere example (examples/cylinder-2k) over HTTP, then loads the pages in Debian's headless
chromium (--dump-dom after a virtual-time budget) and checks the rendered DOM against the API:

  /                 the job in the list, linked to its page, with its state and progress bar;
  /jobs/{id}        the two plots of the paper's Figure 2 (kinetic energy per sphere, log axis;
                    normalised mean height) with as many points as GET /v1/jobs/{id}/series has
                    samples, Figures 3 and 4 (n_t(r), g(r), initial and relaxed) with as many
                    points as GET /v1/jobs/{id}/analysis has bins, the files with their links;
  /jobs/{id}        again on a demd with a token: without it the page asks for the token, with
                    "#token=..." it signs in (and the token leaves the URL) and shows the same;
  /sweeps/{id}      a 2-point sweep of model.mu: the table (one row a job) and the chosen output
                    plotted against model.mu (one dot a job).

The markup the checks read is documented at the top of server/dashboard/app.js
(<svg data-plot=NAME>, <polyline data-series=KEY data-points=N points=...>). Screenshots (and
the dumped DOMs) go to $DASHBOARD_ARTIFACTS (default /tmp/dashboard-screenshots).

Standard library only; run with Debian's /usr/bin/python3. Exit 0: pass; 1: a check failed;
77: skipped (no chromium).
"""

import html.parser
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
EXAMPLE = os.path.join(ROOT, 'examples', 'cylinder-2k')
DEMD = os.environ.get('DEMD_BIN', os.path.join(ROOT, 'build', 'server', 'daemon', 'demd'))
WORKER = os.environ.get('DEM_WORKER_BIN',
                        os.path.join(ROOT, 'build', 'server', 'worker', 'dem-worker'))
ARTIFACTS = os.environ.get('DASHBOARD_ARTIFACTS', '/tmp/dashboard-screenshots')
TOKEN = 'dashboard-test-token-0123456789abcdef'
FAILURES = []


def log(msg):
    print(msg, flush=True)


def check(cond, what):
    if cond:
        log(f'  ok   {what}')
    else:
        log(f'  FAIL {what}')
        FAILURES.append(what)
    return cond


# ------------------------------------------------------------------------------------------
# The daemon

class Daemon:
    def __init__(self, workdir, name, token=None):
        self.dir = os.path.join(workdir, name)
        os.makedirs(self.dir)
        self.token = token
        cmd = [DEMD, '--data-dir', self.dir, '--rpc-listen', '127.0.0.1:0',
               '--http-listen', '127.0.0.1:0', '--workers', '1', '--threads-per-worker', '1',
               '--worker-binary', WORKER]
        if token:
            tf = os.path.join(workdir, f'{name}.token')
            with open(tf, 'w') as f:
                f.write(token + '\n')
            os.chmod(tf, 0o600)
            cmd += ['--token-file', tf]
        self.log_path = os.path.join(workdir, f'{name}.log')
        self.log_file = open(self.log_path, 'w')
        self.proc = subprocess.Popen(cmd, stdout=self.log_file, stderr=subprocess.STDOUT)
        # demd writes DIR/demd.json with the ports it bound (docs/service.md, "Running it")
        info = os.path.join(self.dir, 'demd.json')
        deadline = time.time() + 30
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f'demd exited {self.proc.returncode}: {self.tail()}')
            if os.path.exists(info):
                try:
                    with open(info) as f:
                        self.http_port = json.load(f)['http']['port']
                    break
                except (ValueError, KeyError):
                    pass
            if time.time() > deadline:
                raise RuntimeError(f'demd wrote no demd.json in 30 s: {self.tail()}')
            time.sleep(0.05)
        self.base = f'http://127.0.0.1:{self.http_port}'
        log(f'demd {name}: {self.base} (data {self.dir}{", token" if token else ""})')

    def tail(self):
        self.log_file.flush()
        try:
            with open(self.log_path) as f:
                return f.read()[-3000:]
        except OSError:
            return ''

    def request(self, method, path, body=None, token=True, ctype='application/json'):
        """(status, headers, body bytes); token=True sends this daemon's token, if any."""
        headers = {}
        if body is not None:
            headers['Content-Type'] = ctype
            if not isinstance(body, bytes):
                body = json.dumps(body).encode()
        if token and self.token:
            headers['Authorization'] = f'Bearer {self.token}'
        req = urllib.request.Request(self.base + path, data=body, method=method, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                return r.status, r.headers, r.read()
        except urllib.error.HTTPError as e:
            return e.code, e.headers, e.read()

    def json(self, method, path, body=None, ok=(200, 201)):
        status, _, data = self.request(method, path, body)
        if status not in ok:
            raise RuntimeError(f'{method} {path}: HTTP {status}: {data[:500]!r}')
        return json.loads(data)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log_file.close()


def example_spec(d):
    """The 2k example's spec with its packing uploaded (POST /v1/inputs) first."""
    with open(os.path.join(EXAMPLE, 'spec.json')) as f:
        spec = json.load(f)
    with open(os.path.join(EXAMPLE, spec['packing']['path']), 'rb') as f:
        text = f.read()
    up = d.json('POST', '/v1/inputs?name=cylinder-2k.txt', text)
    spec['packing'] = {'input': up['id']}
    return spec


def wait_ended(d, ids, timeout=180):
    deadline = time.time() + timeout
    jobs = {}
    while True:
        for i in ids:
            jobs[i] = d.json('GET', f'/v1/jobs/{i}')
        if all(j['state'] in ('succeeded', 'failed', 'cancelled') for j in jobs.values()):
            return jobs
        if time.time() > deadline:
            raise RuntimeError('jobs did not end: ' +
                               ', '.join(f'{i} {j["state"]}' for i, j in jobs.items()))
        time.sleep(0.2)


def all_series(d, job_id):
    """Every sample of GET /v1/jobs/{id}/series: ask again from the last step until empty."""
    cols = {}
    since = None
    while True:
        q = '' if since is None else f'?since={since}'
        page = d.json('GET', f'/v1/jobs/{job_id}/series{q}')
        steps = page.get('step', [])
        if not steps:
            return cols
        for k, v in page.items():
            cols.setdefault(k, []).extend(v)
        if since is not None and steps[-1] <= since:
            raise RuntimeError('series: the steps do not rise')
        since = steps[-1]


# ------------------------------------------------------------------------------------------
# The browser and the DOM it rendered

CHROMIUM = None


def chromium(url, name, height=1800, budget=15000):
    """Load url in headless chromium: the DOM after the virtual-time budget, and a screenshot."""
    profile = tempfile.mkdtemp(prefix='chromium-')
    base = [CHROMIUM, '--headless', '--disable-gpu', '--no-sandbox', '--no-first-run',
            '--disable-dev-shm-usage', '--hide-scrollbars', f'--user-data-dir={profile}',
            f'--virtual-time-budget={budget}', f'--window-size=1400,{height}']
    try:
        r = subprocess.run(base + ['--dump-dom', url], capture_output=True, text=True,
                           timeout=120)
        dom = r.stdout
        if r.returncode != 0 or not dom.strip():
            log(f'  chromium --dump-dom exited {r.returncode}: {r.stderr[-1500:]}')
        with open(os.path.join(ARTIFACTS, f'{name}.html'), 'w') as f:
            f.write(dom)
        png = os.path.join(ARTIFACTS, f'{name}.png')
        r = subprocess.run(base + [f'--screenshot={png}', url], capture_output=True, text=True,
                           timeout=120)
        if r.returncode != 0 or not os.path.exists(png):
            log(f'  chromium --screenshot exited {r.returncode}: {r.stderr[-1500:]}')
        else:
            log(f'  screenshot {png}')
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return parse_dom(dom)


class Node:
    def __init__(self, tag, attrs, parent):
        self.tag = tag
        self.attrs = dict(attrs)
        self.parent = parent
        self.children = []
        self.text = []

    def get(self, k, default=None):
        return self.attrs.get(k, default)

    def iter(self):
        yield self
        for c in self.children:
            yield from c.iter()

    def find_all(self, tag=None, **attrs):
        out = []
        for n in self.iter():
            if tag and n.tag != tag:
                continue
            if all((n.get(k.replace('_', '-')) == v) if v is not True
                   else (k.replace('_', '-') in n.attrs) for k, v in attrs.items()):
                out.append(n)
        return out

    def find(self, tag=None, **attrs):
        found = self.find_all(tag, **attrs)
        return found[0] if found else None

    def all_text(self):
        return ''.join(t for n in self.iter() for t in n.text)


VOID = {'area', 'base', 'br', 'col', 'embed', 'hr', 'img', 'input', 'link', 'meta', 'source',
        'track', 'wbr'}


class DomBuilder(html.parser.HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.root = Node('#document', {}, None)
        self.cur = self.root

    def handle_starttag(self, tag, attrs):
        n = Node(tag, attrs, self.cur)
        self.cur.children.append(n)
        if tag not in VOID:
            self.cur = n

    def handle_startendtag(self, tag, attrs):
        self.cur.children.append(Node(tag, attrs, self.cur))

    def handle_endtag(self, tag):
        n = self.cur
        while n is not None and n.tag != tag:
            n = n.parent
        if n is not None and n.parent is not None:
            self.cur = n.parent

    def handle_data(self, data):
        self.cur.text.append(data)


def parse_dom(text):
    b = DomBuilder()
    b.feed(text)
    b.close()
    return b.root


def vertices(polyline):
    return len(polyline.get('points', '').split())


def check_series_line(svg, key, n, what):
    """A plot's line KEY: data-points == n and n vertices."""
    line = svg.find('polyline', data_series=key) if svg else None
    if not check(line is not None, f'{what}: a line {key}'):
        return
    check(line.get('data-points') == str(n) and vertices(line) == n,
          f'{what}: {key} has {n} points (data-points {line.get("data-points")}, '
          f'{vertices(line)} vertices)')


def check_job_page(dom, job, cols, analysis, what):
    n = len(cols['step'])
    main = dom.find('main', id='app')
    check(main is not None and main.get('data-job') == job['id'], f'{what}: the page of job {job["id"]}')
    check(main is not None and main.get('data-state') == job['state'],
          f'{what}: state {job["state"]} (page: {main.get("data-state") if main else None})')
    check(main is not None and main.get('data-samples') == str(n),
          f'{what}: {n} samples held (page: {main.get("data-samples") if main else None})')
    bar = dom.find('div', role='progressbar')
    check(bar is not None and bar.get('aria-valuenow') == '100', f'{what}: progress bar at 100 %')
    ke = dom.find('svg', data_plot='kinetic_energy')
    check(ke is not None, f'{what}: Fig. 2 kinetic energy plot')
    check_series_line(ke, 'kinetic_energy', n, f'{what}: Fig. 2 E_k')
    if ke is not None:
        labels = [t.all_text() for t in ke.find_all('text', **{'class': 'tick-label'})]
        check(any(re.fullmatch(r'1e-\d+', x) for x in labels),
              f'{what}: E_k on a log axis with decades labelled 1e-N ({", ".join(labels)})')
        check('√(d/g)' in ke.all_text(), f'{what}: E_k time axis in √(d/g)')
    mh = dom.find('svg', data_plot='mean_height')
    check(mh is not None, f'{what}: Fig. 2 mean height plot')
    check_series_line(mh, 'mean_height_normalised', n, f'{what}: Fig. 2 h/h0')
    stages = cols.get('stage', [])
    changes = sum(1 for a, b in zip(stages, stages[1:]) if a != b)
    if ke is not None:
        m = len(ke.find_all('line', **{'class': 'stage-marker'}))
        check(m == changes, f'{what}: {changes} stage markers (page: {m})')
    for plot, key in (('neighbours', 'neighbours'), ('rdf', 'rdf')):
        svg = dom.find('svg', data_plot=plot)
        fig = {'neighbours': 'Fig. 3 n_t(r)', 'rdf': 'Fig. 4 g(r)'}[plot]
        check(svg is not None, f'{what}: {fig} plot')
        nr = len(analysis[key]['r'])
        for series in ('initial', 'final'):
            check_series_line(svg, series, nr, f'{what}: {fig}')
        if svg is not None:
            legend = svg.find('g', **{'class': 'legend'})
            text = legend.all_text() if legend else ''
            check('initial' in text and 'relaxed' in text,
                  f'{what}: {fig} legend initial vs relaxed ({text!r})')
    files = {tr.get('data-file') for tr in dom.find_all('tr', data_file=True)}
    check('result.h5' in files and 'summary.json' in files,
          f'{what}: files listed ({", ".join(sorted(files))})')
    link = dom.find('a', download='result.h5')
    check(link is not None and link.get('href') == f'/v1/jobs/{job["id"]}/files/result.h5',
          f'{what}: result.h5 download link')


# ------------------------------------------------------------------------------------------

def main():
    global CHROMIUM
    CHROMIUM = shutil.which('chromium') or shutil.which('chromium-browser')
    if not CHROMIUM:
        log('SKIP: no chromium on PATH (apt-get install chromium)')
        return 77
    for b in (DEMD, WORKER):
        if not os.access(b, os.X_OK):
            log(f'FAIL: {b} is not an executable (set DEMD_BIN and DEM_WORKER_BIN)')
            return 1
    os.makedirs(ARTIFACTS, exist_ok=True)
    log(f'chromium {CHROMIUM}; screenshots in {ARTIFACTS}')
    work = tempfile.mkdtemp(prefix='demd-dashboard-')
    daemons = []
    try:
        # ---- an open demd: the list, the job page, a sweep
        d = Daemon(work, 'open')
        daemons.append(d)
        status, headers, body = d.request('GET', '/')
        check(status == 200 and b'/dashboard/app.js' in body and
              headers.get('Content-Type', '').startswith('text/html'),
              f'GET / serves the dashboard (HTTP {status}, {headers.get("Content-Type")})')
        for path, ctype in (('/dashboard/app.js', 'javascript'), ('/dashboard/style.css', 'text/css')):
            status, headers, _ = d.request('GET', path)
            check(status == 200 and ctype in headers.get('Content-Type', ''),
                  f'GET {path}: HTTP {status}, {headers.get("Content-Type")}')
        spec = example_spec(d)
        job = d.json('POST', '/v1/jobs', {'spec': spec})
        sweep = d.json('POST', '/v1/sweeps', {'spec': spec, 'name': 'dashboard-mu',
                                              'parameters': {'model.mu': [0.4, 0.5]}})
        sweep_jobs = [j['id'] for j in sweep['jobs']]
        status, _, body = d.request('GET', f'/jobs/{job["id"]}')
        check(status == 200 and b'/dashboard/app.js' in body, f'GET /jobs/{job["id"]} serves the page')
        t0 = time.time()
        ended = wait_ended(d, [job['id']] + sweep_jobs)
        job = ended[job['id']]
        log(f'job {job["id"]} {job["state"]} after {time.time() - t0:.1f} s '
            f'({job.get("stop_reason")}, {job["progress"]["step"] if job.get("progress") else "?"} steps)')
        if not check(job['state'] == 'succeeded', f'job {job["id"]} succeeded'):
            raise RuntimeError(f'the example job did not succeed: {json.dumps(job)[:1000]}')
        cols = all_series(d, job['id'])
        analysis = d.json('GET', f'/v1/jobs/{job["id"]}/analysis')
        n = len(cols.get('step', []))
        log(f'series: {n} samples; n_t(r) {len(analysis["neighbours"]["r"])} bins, '
            f'g(r) {len(analysis["rdf"]["r"])} bins')
        check(n > 100 and all(len(v) == n for v in cols.values()), f'series: {n} samples in every column')

        log('page / (job list)')
        dom = chromium(d.base + '/', 'list')
        row = dom.find('tr', data_job=job['id'])
        check(row is not None, f'list: a row for job {job["id"]}')
        if row is not None:
            check(row.find('a', href=f'/jobs/{job["id"]}') is not None, 'list: the row links to the job page')
            check(row.get('data-state') == 'succeeded', 'list: the row says succeeded')
            bar = row.find('div', role='progressbar')
            check(bar is not None and '100' in bar.all_text(), 'list: progress bar with 100 %')
            check(job['id'] in row.all_text(), 'list: the id is shown')
        check(dom.find('tr', data_sweep=sweep['id']) is not None, f'list: sweep {sweep["id"]} listed')

        log(f'page /jobs/{job["id"]}')
        dom = chromium(f'{d.base}/jobs/{job["id"]}', 'job', height=3000)
        check_job_page(dom, job, cols, analysis, 'job page')

        log(f'page /sweeps/{sweep["id"]}')
        dom = chromium(f'{d.base}/sweeps/{sweep["id"]}?x=model.mu&y=steps', 'sweep')
        status, _, csv = d.request('GET', f'/v1/sweeps/{sweep["id"]}/table.csv')
        csv_rows = [r for r in csv.decode().split('\r\n')[1:] if r]
        table = dom.find('table', id='sweep-csv')
        rows = table.find_all('tr', data_job=True) if table else []
        check(len(rows) == len(csv_rows) == 2,
              f'sweep: the table has a row per job (page {len(rows)}, table.csv {len(csv_rows)})')
        check({r.get('data-job') for r in rows} == set(sweep_jobs), 'sweep: the rows are its jobs')
        xsel = dom.find('select', id='sweep-x')
        ysel = dom.find('select', id='sweep-y')
        check(xsel is not None and 'model.mu' in [o.get('value') for o in xsel.find_all('option')],
              'sweep: model.mu offered as the parameter')
        check(ysel is not None and 'steps' in [o.get('value') for o in ysel.find_all('option')],
              'sweep: steps offered as an output')
        svg = dom.find('svg', data_plot='sweep')
        check(svg is not None and svg.get('data-x') == 'model.mu' and svg.get('data-y') == 'steps',
              'sweep: steps plotted against model.mu')
        dots = svg.find('g', **{'class': 'dots'}) if svg else None
        check(dots is not None and dots.get('data-points') == '2' and len(dots.find_all('circle')) == 2,
              'sweep: one dot per job')

        # ---- a running job: the live page (the stream's series), then cancelled
        live_spec = json.loads(json.dumps(spec))
        live_spec['name'] = 'dashboard-live-tilt'
        # a tilt that no avalanche ends: 600 time units at 0.1 degree per unit, cancelled below
        live_spec['protocol'] = [
            {'kind': 'relax', 'name': 'settle'},
            {'kind': 'tilt', 'name': 'tilt', 'axis': [1, 0, 0], 'rate': 0.1, 'max_angle': 60,
             'avalanche': {'kinetic_energy_per_sphere': 1e6}}]
        live = d.json('POST', '/v1/jobs', {'spec': live_spec})
        deadline = time.time() + 120
        while True:  # until the tilt stage has begun
            live = d.json('GET', f'/v1/jobs/{live["id"]}')
            stage = ((live.get('progress') or {}).get('stage') or {}).get('index', 0)
            if live['state'] != 'running' and live['state'] != 'queued':
                break
            if live['state'] == 'running' and stage >= 1:
                break
            if time.time() > deadline:
                raise RuntimeError(f'the live job did not reach its tilt: {json.dumps(live)[:800]}')
            time.sleep(0.2)
        log(f'page /jobs/{live["id"]} while it runs ({live["state"]}, step {live["progress"]["step"]})')
        dom = chromium(f'{d.base}/jobs/{live["id"]}', 'job-running', height=1300, budget=5000)
        after = d.json('GET', f'/v1/jobs/{live["id"]}')
        main = dom.find('main', id='app')
        samples = int(main.get('data-samples', '0')) if main else 0
        check(samples > 0, f'running job: {samples} samples shown')
        ke = dom.find('svg', data_plot='kinetic_energy')
        mh = dom.find('svg', data_plot='mean_height')
        check_series_line(ke, 'kinetic_energy', samples, 'running job: E_k')
        check_series_line(mh, 'mean_height_normalised', samples, 'running job: h/h0')
        marker = ke.find('line', **{'class': 'stage-marker'}) if ke else None
        check(marker is not None and marker.get('data-stage') == '1',
              'running job: a stage marker where the tilt begins')
        labels = [x.all_text() for x in ke.find_all('text', **{'class': 'stage-label'})] if ke else []
        check('tilt' in labels and 'settle' in labels, f'running job: stages labelled ({labels})')
        if after['state'] == 'running':
            check(main.get('data-state') == 'running', 'running job: the page says running')
            check(dom.find('button', id='cancel') is not None, 'running job: a cancel button')
            ended = d.json('POST', f'/v1/jobs/{live["id"]}/cancel')
            ended = wait_ended(d, [live['id']])[live['id']]
            check(ended['state'] == 'cancelled', f'running job: cancelled ({ended["state"]})')
            log(f'page /jobs/{live["id"]} cancelled')
            dom = chromium(f'{d.base}/jobs/{live["id"]}', 'job-cancelled', height=3000)
            main = dom.find('main', id='app')
            check(main is not None and main.get('data-state') == 'cancelled', 'cancelled job: the page says cancelled')
            check(dom.find('button', id='cancel') is None, 'cancelled job: no cancel button')
            lcols = all_series(d, live['id'])
            check(main is not None and main.get('data-samples') == str(len(lcols['step'])),
                  f'cancelled job: all {len(lcols["step"])} samples')
        else:
            log(f'  (the live job ended {after["state"]} before the page was read: no cancel check)')

        # ---- a demd with a token: sign in with #token=
        t = Daemon(work, 'token', token=TOKEN)
        daemons.append(t)
        status, _, _ = t.request('GET', '/v1/jobs', token=False)
        check(status == 401, f'token demd: /v1/jobs without the token is 401 (got {status})')
        status, _, body = t.request('GET', '/', token=False)
        check(status == 200 and b'/dashboard/app.js' in body, 'token demd: / needs no token')
        tjob = t.json('POST', '/v1/jobs', {'spec': example_spec(t)})
        tjob = wait_ended(t, [tjob['id']])[tjob['id']]
        check(tjob['state'] == 'succeeded', f'token demd: job {tjob["id"]} succeeded')
        tcols = all_series(t, tjob['id'])
        tanalysis = t.json('GET', f'/v1/jobs/{tjob["id"]}/analysis')

        log(f'page /jobs/{tjob["id"]} without a token')
        dom = chromium(f'{t.base}/jobs/{tjob["id"]}', 'token-signin')
        signin = dom.find('section', id='signin')
        check(signin is not None and 'hidden' not in signin.attrs, 'token demd: the page asks for the token')
        check(dom.find('svg', data_plot='kinetic_energy') is None or
              dom.find('main', id='app').get('data-state') is None, 'token demd: no job data without it')

        log(f'page /jobs/{tjob["id"]}#token=...')
        dom = chromium(f'{t.base}/jobs/{tjob["id"]}#token={TOKEN}', 'token-job', height=3000)
        signin = dom.find('section', id='signin')
        check(signin is not None and 'hidden' in signin.attrs, 'token demd: signed in, the form hidden')
        check_job_page(dom, tjob, tcols, tanalysis, 'token job page')
        check(TOKEN not in ''.join(n.get('href', '') for n in dom.find_all('a')),
              'token demd: the token is in no link')
    except Exception as e:  # noqa: BLE001 - a test reports whatever stopped it
        log(f'FAIL: {type(e).__name__}: {e}')
        FAILURES.append(str(e))
        for dm in daemons:
            log(f'--- {dm.log_path}\n{dm.tail()}')
    finally:
        for dm in daemons:
            dm.stop()
        if not FAILURES:
            shutil.rmtree(work, ignore_errors=True)
        else:
            log(f'kept {work}')
    if FAILURES:
        log(f'{len(FAILURES)} check(s) failed')
        return 1
    log('all dashboard checks passed')
    return 0


if __name__ == '__main__':
    sys.exit(main())
