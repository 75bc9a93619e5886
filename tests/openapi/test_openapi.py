#!/usr/bin/python3
"""The OpenAPI document of demd's HTTP API (proto/openapi.json), checked three ways.

1. Well formed: OpenAPI 3.1 structure, every schema a valid JSON Schema draft 2020-12 schema with
   known keywords only, every $ref resolved (/v1/job-spec.schema.json to
   proto/job_spec.schema.json), every path parameter declared, every component used.
2. Examples: every shipped job spec under examples/ validates against the job spec schema, and
   every example the document gives (request bodies, responses) against its schema.
3. A real demd (DEMD_BIN, DEM_WORKER_BIN): one 2k job, a 2-point sweep, then every documented
   (method, path) with real ids; each answer must have a documented status and content type, and
   each JSON answer, and each Server-Sent Event's data, must validate against the documented
   schema (errors against Error). Undocumented methods must be 405 with an Allow header of exactly
   the documented ones (and, with cors-origin, a preflight naming them), a HEAD answer must end
   with its headers, and with a token-file exactly the routes marked security: [] must answer
   without the token. The served /v1/openapi.json and /v1/job-spec.schema.json are the files in
   proto/.

Run: /usr/bin/python3 tests/openapi/test_openapi.py [-v] (stdlib and python3-jsonschema only).
"""

import copy
import hashlib
import http.client
import itertools
import json
import os
import re
import signal
import socket
import subprocess
import tempfile
import time
import unittest
import urllib.parse
from pathlib import Path

from jsonschema import Draft202012Validator, RefResolver

ROOT = Path(__file__).resolve().parents[2]
DOC_PATH = ROOT / "proto" / "openapi.json"
SPEC_SCHEMA_PATH = ROOT / "proto" / "job_spec.schema.json"
EXAMPLES = ROOT / "examples"
PACKING_2K = EXAMPLES / "cylinder-2k" / "cylinder-2k.txt"
SPEC_2K = EXAMPLES / "cylinder-2k" / "spec.json"

# The document as if fetched from a demd: its relative $ref /v1/job-spec.schema.json then names
# the schema demd serves there.
DOC_URI = "http://demd.test/v1/openapi.json"
SPEC_URI = urllib.parse.urljoin(DOC_URI, "/v1/job-spec.schema.json")

METHODS = ["get", "put", "post", "delete", "options", "head", "patch", "trace"]

# The routes that need no token: health, the API's own documents, the dashboard.
NO_TOKEN_ROUTES = {
    ("get", "/v1/health"), ("get", "/v1/openapi.json"), ("get", "/v1/job-spec.schema.json"),
    ("get", "/"), ("get", "/jobs/{id}"), ("get", "/sweeps/{id}"), ("get", "/dashboard/{name}"),
}

# JSON Schema draft 2020-12 keywords (core, applicator, unevaluated, validation, meta-data,
# format, content), and the few OpenAPI 3.1 adds to a Schema Object.
SCHEMA_KEYWORDS = {
    "$schema", "$id", "$ref", "$anchor", "$dynamicRef", "$dynamicAnchor", "$vocabulary",
    "$comment", "$defs",
    "allOf", "anyOf", "oneOf", "not", "if", "then", "else", "dependentSchemas", "prefixItems",
    "items", "contains", "properties", "patternProperties", "additionalProperties",
    "propertyNames", "unevaluatedItems", "unevaluatedProperties",
    "type", "const", "enum", "multipleOf", "maximum", "exclusiveMaximum", "minimum",
    "exclusiveMinimum", "maxLength", "minLength", "pattern", "maxItems", "minItems",
    "uniqueItems", "maxContains", "minContains", "maxProperties", "minProperties", "required",
    "dependentRequired",
    "title", "description", "default", "deprecated", "readOnly", "writeOnly", "examples",
    "format", "contentEncoding", "contentMediaType", "contentSchema",
    "discriminator", "xml", "externalDocs", "example",
}
# Where a schema holds schemas: keyword -> how ("one", "list", "map").
SUBSCHEMAS = {
    "allOf": "list", "anyOf": "list", "oneOf": "list", "prefixItems": "list",
    "not": "one", "if": "one", "then": "one", "else": "one", "items": "one", "contains": "one",
    "additionalProperties": "one", "propertyNames": "one", "unevaluatedItems": "one",
    "unevaluatedProperties": "one", "contentSchema": "one",
    "properties": "map", "patternProperties": "map", "$defs": "map", "dependentSchemas": "map",
}


def load_json(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


DOC = load_json(DOC_PATH)
SPEC_SCHEMA = load_json(SPEC_SCHEMA_PATH)


def make_resolver():
    store = {SPEC_URI: SPEC_SCHEMA}
    if "$id" in SPEC_SCHEMA:
        store[SPEC_SCHEMA["$id"]] = SPEC_SCHEMA
    return RefResolver(base_uri=DOC_URI, referrer=DOC, store=store)


def deref(obj):
    """A component reached through $ref (#/components/...), or obj itself."""
    while isinstance(obj, dict) and "$ref" in obj and obj["$ref"].startswith("#/"):
        node = DOC
        for part in obj["$ref"][2:].split("/"):
            node = node[part.replace("~1", "/").replace("~0", "~")]
        obj = node
    return obj


def validator_for(schema):
    return Draft202012Validator(schema, resolver=make_resolver())


def schema_errors(instance, schema):
    errors = sorted(validator_for(schema).iter_errors(instance), key=lambda e: list(e.path))
    return ["%s: %s" % ("/".join(str(p) for p in e.absolute_path) or "(root)", e.message)
            for e in errors[:10]]


def component(name):
    return {"$ref": "#/components/schemas/" + name}


def operations():
    """(template, method, operation, path item) of every operation in the document."""
    for template, item in DOC["paths"].items():
        for method in METHODS:
            if method in item:
                yield template, method, item[method], item


def operation_parameters(item, op):
    params = {}
    for p in item.get("parameters", []) + op.get("parameters", []):
        p = deref(p)
        params[(p["name"], p["in"])] = p
    return params


def media_types(obj):
    """Every Media Type object under a request body or response (with its place)."""
    for place, mt in obj.get("content", {}).items():
        yield place, mt


def schemas_of_document():
    """(place, schema) of every schema the document holds outside components/schemas' insides."""
    for name, s in DOC["components"]["schemas"].items():
        yield "components/schemas/" + name, s
    for name, p in DOC["components"].get("parameters", {}).items():
        yield "components/parameters/%s/schema" % name, p["schema"]
    for name, h in DOC["components"].get("headers", {}).items():
        yield "components/headers/%s/schema" % name, h["schema"]
    for name, r in DOC["components"].get("responses", {}).items():
        for mt_name, mt in media_types(r):
            yield "components/responses/%s/%s" % (name, mt_name), mt["schema"]
    for template, method, op, item in operations():
        where = "%s %s" % (method.upper(), template)
        for p in item.get("parameters", []) + op.get("parameters", []):
            if "$ref" not in p:
                yield where + " parameter " + p["name"], p["schema"]
        body = op.get("requestBody")
        if body:
            for mt_name, mt in media_types(deref(body)):
                yield where + " requestBody " + mt_name, mt["schema"]
        for status, r in op["responses"].items():
            if "$ref" in r:
                continue
            for mt_name, mt in media_types(r):
                yield "%s %s %s" % (where, status, mt_name), mt["schema"]
            for h_name, h in r.get("headers", {}).items():
                if "$ref" not in h:
                    yield "%s %s header %s" % (where, status, h_name), h["schema"]


def walk_schema(schema, place, visit):
    if not isinstance(schema, dict):
        return
    visit(schema, place)
    for key, how in SUBSCHEMAS.items():
        if key not in schema:
            continue
        sub = schema[key]
        if how == "one":
            walk_schema(sub, place + "/" + key, visit)
        elif how == "list":
            for i, s in enumerate(sub):
                walk_schema(s, "%s/%s/%d" % (place, key, i), visit)
        else:
            for k, s in sub.items():
                walk_schema(s, "%s/%s/%s" % (place, key, k), visit)


def all_refs(node, place=()):
    """(the keys on the way, the reference) of every $ref under node."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "$ref" and isinstance(v, str):
                yield place, v
            else:
                yield from all_refs(v, place + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from all_refs(v, place + (str(i),))


def set_path(spec, dotted, value):
    """A sweep point's value into a spec (docs/service.md, "Dotted paths")."""
    node = spec
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            key = int(part)
        else:
            key = part
            if not last and key not in node:
                node[key] = {}
        if last:
            node[key] = value
        else:
            node = node[key]


def sweep_points(body):
    paths = sorted(body["parameters"])
    lists = [body["parameters"][p] for p in paths]
    if body.get("mode", "product") == "zip":
        combos = list(zip(*lists))
    else:
        combos = list(itertools.product(*lists))
    for combo in combos:
        spec = copy.deepcopy(body["spec"])
        for p, v in zip(paths, combo):
            set_path(spec, p, v)
        yield dict(zip(paths, combo)), spec


# ============================================================================= 1. the document


class DocumentIsWellFormed(unittest.TestCase):

    def test_top_level(self):
        self.assertEqual(DOC["openapi"], "3.1.0")
        self.assertEqual(DOC["jsonSchemaDialect"], "https://json-schema.org/draft/2020-12/schema")
        self.assertEqual(DOC["info"]["version"], "1")
        self.assertTrue(DOC["info"]["title"])
        self.assertEqual(DOC["servers"], [{"url": "/"}])
        self.assertEqual(DOC["security"], [{"bearer": []}])
        bearer = DOC["components"]["securitySchemes"]["bearer"]
        self.assertEqual((bearer["type"], bearer["scheme"]), ("http", "bearer"))
        allowed = {"openapi", "info", "jsonSchemaDialect", "servers", "paths", "webhooks",
                   "components", "security", "tags", "externalDocs"}
        self.assertLessEqual(set(DOC), allowed)

    def test_every_schema_is_a_draft_2020_12_schema(self):
        count = 0
        for place, schema in schemas_of_document():
            count += 1
            with self.subTest(place=place):
                Draft202012Validator.check_schema(schema)
                unknown = []

                def visit(s, where):
                    unknown.extend("%s: %s" % (where, k) for k in s if k not in SCHEMA_KEYWORDS)

                walk_schema(schema, place, visit)
                self.assertEqual(unknown, [], "keywords that are not JSON Schema's")
        self.assertGreater(count, 50)
        Draft202012Validator.check_schema(SPEC_SCHEMA)

    def test_every_ref_resolves(self):
        resolver = make_resolver()
        refs = list(all_refs(DOC))
        self.assertGreater(len(refs), 50)
        for place, ref in refs:
            where = "/".join(place)
            with self.subTest(place=where, ref=ref):
                _, target = resolver.resolve(ref)
                self.assertIsInstance(target, dict)
                # A parameter where a parameter belongs, a response where a response does...
                parent = place[-2] if len(place) >= 2 else ""
                kind = ref.split("/")[2] if ref.startswith("#/components/") else "schemas"
                if place[:2] == ("components", kind):
                    continue  # a component that is a reference itself
                if kind == "schemas":
                    self.assertNotIn(parent, ("parameters", "responses", "headers"), where)
                else:
                    self.assertEqual(parent, kind, "a %s reference at %s" % (kind, where))
        # The job spec's own references, from its $id.
        spec_resolver = RefResolver.from_schema(SPEC_SCHEMA)
        for place, ref in all_refs(SPEC_SCHEMA):
            with self.subTest(place="/".join(place), ref=ref):
                spec_resolver.resolve(ref)
        # The job spec is referred to in one place only.
        spec_refs = [p for p, r in refs if r == "/v1/job-spec.schema.json"]
        self.assertEqual(spec_refs, [("components", "schemas", "JobSpec")])

    def test_every_component_is_used(self):
        text = json.dumps(DOC)
        for kind in ("schemas", "parameters", "responses", "headers"):
            for name in DOC["components"].get(kind, {}):
                if (kind, name) == ("responses", "MethodNotAllowed"):
                    continue  # what every route answers for the methods it does not list
                with self.subTest(component=kind + "/" + name):
                    self.assertTrue('"#/components/%s/%s"' % (kind, name) in text, "unused")

    def test_paths_and_parameters(self):
        op_ids = set()
        tags = {t["name"] for t in DOC.get("tags", [])}
        for template, method, op, item in operations():
            where = "%s %s" % (method.upper(), template)
            with self.subTest(operation=where):
                self.assertTrue(template.startswith("/"))
                self.assertNotIn("//", template)
                self.assertLessEqual(set(item), set(METHODS) | {"parameters", "summary",
                                                                "description", "servers",
                                                                "$ref"})
                # operationIds: unique, and present.
                self.assertIn("operationId", op)
                self.assertNotIn(op["operationId"], op_ids)
                op_ids.add(op["operationId"])
                self.assertLessEqual(set(op.get("tags", [])), tags)
                # Every {name} of the template declared as a required path parameter, and no other.
                declared = operation_parameters(item, op)
                names = set(re.findall(r"\{([^}]+)\}", template))
                in_path = {n for (n, where_) in declared if where_ == "path"}
                self.assertEqual(names, in_path)
                for (n, where_), p in declared.items():
                    self.assertIn(where_, ("path", "query", "header", "cookie"))
                    self.assertIn("schema", p)
                    if where_ == "path":
                        self.assertIs(p.get("required"), True, "path parameter %s" % n)
                # Responses: a 2xx, valid status keys, a description each.
                self.assertTrue(any(s.startswith("2") for s in op["responses"]))
                for status, r in op["responses"].items():
                    self.assertRegex(status, r"^(default|[1-5][0-9][0-9]|[1-5]XX)$")
                    self.assertIn("description", deref(r))
                    for mt_name, mt in media_types(deref(r)):
                        self.assertIn("schema", mt, "%s %s" % (status, mt_name))
                    if status[0] in "45" and "content" in deref(r):
                        self.assertEqual(set(deref(r)["content"]), {"application/json"})
                        self.assertEqual(deref(r)["content"]["application/json"]["schema"],
                                         component("Error"))
                if "requestBody" in op:
                    self.assertTrue(deref(op["requestBody"])["content"])
                # Security: exactly the public routes are open.
                public = (method, template) in NO_TOKEN_ROUTES
                self.assertEqual(op.get("security") == [], public)
                if "security" in op and op["security"]:
                    for req in op["security"]:
                        self.assertLessEqual(set(req), set(DOC["components"]["securitySchemes"]))
        # The JSON-RPC methods with an HTTP route are that route's operationId.
        for m in ("job.submit", "job.status", "job.list", "job.cancel", "job.delete", "job.files",
                  "job.fetch", "job.watch", "input.upload", "sweep.submit", "sweep.status",
                  "sweep.list", "sweep.cancel", "sweep.delete", "sweep.table"):
            self.assertIn(m, op_ids)
        for (method, template) in NO_TOKEN_ROUTES:
            self.assertIn(method, DOC["paths"][template])

    def test_the_error_envelope_is_the_servers(self):
        # server/daemon/errors.cpp, http_error_body: {"error": {"code", "message", "details"}}.
        err = DOC["components"]["schemas"]["Error"]
        self.assertEqual(err["required"], ["error"])
        inner = err["properties"]["error"]
        self.assertEqual(sorted(inner["required"]), ["code", "details", "message"])
        ok = {"error": {"code": "not_found", "message": "no job 'x'", "details": {"id": "x"}}}
        self.assertEqual(schema_errors(ok, component("Error")), [])
        self.assertNotEqual(schema_errors({"error": {"code": "nope", "message": "",
                                                     "details": {}}}, component("Error")), [])


# ============================================================================= 2. examples


def shipped_specs():
    specs = []
    for path in sorted(EXAMPLES.rglob("*.json")):
        data = load_json(path)
        if isinstance(data, dict) and "packing" in data:
            specs.append((path, data))
    return specs


class ExamplesValidate(unittest.TestCase):

    def test_shipped_specs_are_job_specs(self):
        specs = shipped_specs()
        self.assertGreaterEqual(len(specs), 10, [str(p) for p, _ in specs])
        for path, spec in specs:
            with self.subTest(spec=str(path.relative_to(ROOT))):
                self.assertEqual(schema_errors(spec, component("JobSpec")), [])

    def test_a_bad_spec_is_refused(self):
        spec = load_json(SPEC_2K)
        spec["run"]["max_stepz"] = 1
        self.assertNotEqual(schema_errors(spec, component("JobSpec")), [])
        self.assertNotEqual(schema_errors({"spec": {}}, component("SubmitJob")), [])

    def test_documented_examples(self):
        count = 0
        for template, method, op, item in operations():
            where = "%s %s" % (method.upper(), template)
            places = []
            if "requestBody" in op:
                places += [("requestBody " + n, mt) for n, mt in
                           media_types(deref(op["requestBody"]))]
            for status, r in op["responses"].items():
                places += [("%s %s" % (status, n), mt) for n, mt in media_types(deref(r))]
            for place, mt in places:
                examples = [("example", mt["example"])] if "example" in mt else []
                examples += [(k, deref(v)["value"]) for k, v in mt.get("examples", {}).items()]
                for name, value in examples:
                    count += 1
                    with self.subTest(operation=where, place=place, example=name):
                        if not mt.get("schema", {}).get("type") == "string" or \
                                isinstance(value, str):
                            self.assertEqual(schema_errors(value, mt["schema"]), [])
                        if op["operationId"] == "sweep.submit" and place.startswith("request"):
                            # Every point of the sweep is a job spec.
                            for point, spec in sweep_points(value):
                                self.assertEqual(schema_errors(spec, component("JobSpec")), [],
                                                 "point %s" % point)
            if "requestBody" in op and any(n == "application/json" for n, _ in
                                           media_types(deref(op["requestBody"]))):
                self.assertTrue(deref(op["requestBody"])["content"]["application/json"]
                                .get("examples"), "%s: give request examples" % where)
        self.assertGreater(count, 8)


# ============================================================================= 3. a real demd


def env_binary(var, default):
    value = os.environ.get(var)
    return Path(value) if value else ROOT / default


DEMD_BIN = env_binary("DEMD_BIN", "build/server/daemon/demd")
WORKER_BIN = env_binary("DEM_WORKER_BIN", "build/server/worker/dem-worker")
HAVE_BINARIES = DEMD_BIN.is_file() and WORKER_BIN.is_file()


class Answer:
    def __init__(self, status, headers, body):
        self.status = status
        self.headers = headers  # lower-case names
        self.body = body

    @property
    def content_type(self):
        return self.headers.get("content-type", "").split(";")[0].strip().lower()

    def json(self):
        return json.loads(self.body.decode("utf-8"))


class Demd:
    """A demd on 127.0.0.1 port 0 with its own data folder."""

    def __init__(self, token=None, extra_args=()):
        self.dir = tempfile.TemporaryDirectory(prefix="demd-openapi-")
        self.data = Path(self.dir.name) / "data"
        args = [str(DEMD_BIN), "--data-dir", str(self.data), "--rpc-listen", "127.0.0.1:0",
                "--http-listen", "127.0.0.1:0", "--workers", "1", "--threads-per-worker", "1",
                "--worker-binary", str(WORKER_BIN)]
        self.token = token
        if token:
            token_file = Path(self.dir.name) / "token"
            token_file.write_text(token + "\n")
            token_file.chmod(0o600)
            args += ["--token-file", str(token_file)]
        args += list(extra_args)
        self.log = open(Path(self.dir.name) / "demd.log", "w+")
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=self.log, text=True)
        line = self.proc.stdout.readline()  # "demd 0.1.0: rpc HOST:PORT http HOST:PORT data DIR"
        info_path = self.data / "demd.json"
        deadline = time.monotonic() + 20
        while not info_path.is_file():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("demd did not start (%r): %s" % (line, self.stderr()))
            time.sleep(0.05)
        info = json.loads(info_path.read_text())
        self.host, self.port = info["http"]["host"], info["http"]["port"]

    def stderr(self):
        self.log.flush()
        self.log.seek(0)
        return self.log.read()[-4000:]

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.proc.stdout.close()
        self.log.close()
        self.dir.cleanup()

    def connection(self, timeout=30):
        return http.client.HTTPConnection(self.host, self.port, timeout=timeout)

    def request(self, method, target, body=None, headers=None, token=True):
        h = dict(headers or {})
        if token and self.token and "Authorization" not in h:
            h["Authorization"] = "Bearer " + self.token
        if isinstance(body, (dict, list)):
            body = json.dumps(body).encode()
            h.setdefault("Content-Type", "application/json")
        elif isinstance(body, str):
            body = body.encode()
        conn = self.connection()
        try:
            conn.request(method, target, body=body, headers=h)
            r = conn.getresponse()
            data = b"" if method == "HEAD" else r.read()
            return Answer(r.status, {k.lower(): v for k, v in r.getheaders()}, data)
        finally:
            conn.close()


def target_of(template, values, query=None):
    def fill(m):
        return urllib.parse.quote(values[m.group(1)], safe="")
    t = re.sub(r"\{([^}]+)\}", fill, template)
    if query:
        t += "?" + urllib.parse.urlencode(query, safe=",")
    return t


class EventStream:
    """GET /v1/jobs/{id}/events, read an event at a time."""

    def __init__(self, demd, job_id, timeout=120):
        self.conn = demd.connection(timeout=timeout)
        h = {"Accept": "text/event-stream"}
        if demd.token:
            h["Authorization"] = "Bearer " + demd.token
        self.conn.request("GET", target_of("/v1/jobs/{id}/events", {"id": job_id}), headers=h)
        self.response = self.conn.getresponse()
        self.status = self.response.status
        self.headers = {k.lower(): v for k, v in self.response.getheaders()}

    def next_event(self):
        """{"id", "event", "data"} of the next event; None at the end of the stream."""
        event = {}
        while True:
            line = self.response.readline()
            if not line:
                return None
            line = line.decode("utf-8").rstrip("\n")
            if line == "":
                if event:
                    return event
            elif not line.startswith(":"):
                field, _, value = line.partition(":")
                event[field] = value[1:] if value.startswith(" ") else value

    def until_end(self):
        events = []
        while True:
            e = self.next_event()
            if e is None:
                return events
            events.append(e)
            if e.get("event") == "end":
                return events

    def close(self):
        self.conn.close()


# The data of each event kind, as the document names it.
SSE_EVENTS = DOC["paths"]["/v1/jobs/{id}/events"]["get"]["responses"]["200"]["x-sse-events"]


@unittest.skipUnless(HAVE_BINARIES, "no demd / dem-worker (set DEMD_BIN, DEM_WORKER_BIN)")
class RealDaemonAnswersAsDocumented(unittest.TestCase):
    """Every documented route against a demd running real jobs (the tests run in order)."""

    answered = {}  # (method, template) -> set of statuses

    @classmethod
    def setUpClass(cls):
        cls.d = Demd()
        cls.ids = {}

    @classmethod
    def tearDownClass(cls):
        cls.d.stop()

    # ---- calling and checking

    def call(self, method, template, values=None, query=None, body=None, headers=None,
             expect=None):
        """One request to a documented route; its answer checked against the document."""
        target = target_of(template, values or {}, query)
        a = self.d.request(method, target, body=body, headers=headers)
        where = "%s %s -> %d" % (method, target, a.status)
        self.check_answer(method, template, a, where)
        self.answered.setdefault((method.lower(), template), set()).add(a.status)
        if expect is not None:
            self.assertEqual(a.status, expect, "%s: %s" % (where, a.body[:600]))
        return a

    def check_answer(self, method, template, a, where):
        op = DOC["paths"][template][method.lower()]
        responses = op["responses"]
        r = responses.get(str(a.status)) or responses.get("%dXX" % (a.status // 100))
        self.assertIsNotNone(r, "%s: status not documented (%s)" % (where, a.body[:400]))
        r = deref(r)
        if a.status >= 400:
            self.assertEqual(a.content_type, "application/json", where)
            if method != "HEAD":
                code = a.json().get("error", {}).get("code")
                self.assertNotIn(code, ("method_not_found", "method_not_allowed"),
                                 "%s: the server has no such route: %s" % (where, a.body[:300]))
        for h in r.get("headers", {}):
            self.assertIn(h.lower(), a.headers, "%s: header %s" % (where, h))
        if method == "HEAD":
            return
        content = r.get("content", {})
        if not content:
            return
        self.assertIn(a.content_type, content, "%s: content type %r not documented (%s)"
                      % (where, a.headers.get("content-type"), list(content)))
        schema = content[a.content_type]["schema"]
        if a.status == 206 or not (a.content_type.startswith("text/") or
                                   a.content_type in ("application/json", "application/xml")):
            return  # bytes (a part of a file, an HDF5 file)
        if a.content_type == "application/json":
            value = a.json()
            self.assertEqual(schema_errors(value, schema), [], where)
            if a.status >= 400:
                self.assertEqual(schema_errors(value, component("Error")), [], where)
        else:
            text = a.body.decode("utf-8")  # every text answer is UTF-8
            self.assertEqual(schema_errors(text, schema), [], where)

    def job_spec_on_input(self, **changes):
        spec = load_json(SPEC_2K)
        spec["packing"] = {"input": self.ids["input"]}  # as dem-client rewrites it
        for path, value in changes.items():
            set_path(spec, path, value)
        return spec

    def wait_for(self, what, predicate, timeout=120, every=0.2):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            time.sleep(every)
        self.fail("timed out waiting for " + what)

    # ---- the scenario

    def test_00_service_documents(self):
        a = self.call("GET", "/v1/health", expect=200)
        self.assertEqual(a.json()["status"], "ok")
        a = self.call("GET", "/metrics", expect=200)
        self.assertIn("demd_uptime_seconds", a.body.decode())
        served = self.call("GET", "/v1/openapi.json", expect=200)
        self.call("GET", "/v1/openapi.json", headers={"If-None-Match": served.headers["etag"]},
                  expect=304)
        schema = self.call("GET", "/v1/job-spec.schema.json", expect=200)
        a = self.call("GET", "/v1/job-spec.schema.json",
                      headers={"If-None-Match": schema.headers["etag"]}, expect=304)
        self.assertEqual(a.body, b"")
        self.call("GET", "/v1/job-spec.schema.json", headers={"If-None-Match": '"other"'},
                  expect=200)
        # The served documents are proto's (demd embeds them when it is built).
        self.assertEqual(schema.json(), SPEC_SCHEMA,
                         "the served /v1/job-spec.schema.json is not proto/job_spec.schema.json")
        self.assertEqual(served.json(), DOC, "the served /v1/openapi.json is not "
                         "proto/openapi.json (rebuild demd after changing it)")

    def test_01_upload(self):
        text = PACKING_2K.read_bytes()
        a = self.call("POST", "/v1/inputs", query={"name": "cylinder-2k.txt"}, body=text,
                      headers={"Content-Type": "text/plain"}, expect=201)
        up = a.json()
        self.assertEqual(up["sha256"], hashlib.sha256(text).hexdigest())
        self.assertEqual(up["name"], "cylinder-2k.txt")
        self.ids["input"] = up["id"]
        self.call("POST", "/v1/inputs", query={"name": "cyl.txt", "columns": "x,y,z,d"},
                  body=text, expect=201)
        self.call("POST", "/v1/inputs", query={"colour": "red"}, body=text, expect=400)
        self.call("POST", "/v1/inputs", query={"columns": "x,y"}, body=text, expect=400)
        a = self.call("POST", "/v1/inputs", query={"name": "bad.txt"}, body=b"0 0\n", expect=422)
        self.assertEqual(a.json()["error"]["code"], "bad_packing")

    def test_02_submit_the_job(self):
        body = {"spec": self.job_spec_on_input(), "idempotency_key": "openapi-test-1"}
        a = self.call("POST", "/v1/jobs", body=body, expect=201)
        job = a.json()
        self.assertEqual(job["state"], "queued")
        self.ids["job"] = job["id"]
        # The analysis does not exist before the result does.
        self.call("GET", "/v1/jobs/{id}/analysis", {"id": job["id"]}, expect=404)
        # A replay: 200, the same job; the key with another request: 409.
        a = self.call("POST", "/v1/jobs", body=body, expect=200)
        self.assertEqual(a.json()["id"], job["id"])
        a = self.call("POST", "/v1/jobs", body=dict(body, priority=3), expect=409)
        a = self.call("POST", "/v1/jobs", body={"spec": self.job_spec_on_input()},
                      headers={"Idempotency-Key": "openapi-test-1"}, expect=200)
        self.assertEqual(a.json()["id"], job["id"])
        # Refusals.
        self.call("POST", "/v1/jobs", body=b"{not json", expect=400)
        self.call("POST", "/v1/jobs", body=[1, 2], expect=400)
        self.call("POST", "/v1/jobs", body={"spec": self.job_spec_on_input(), "colour": 1},
                  expect=400)
        a = self.call("POST", "/v1/jobs", body={"spec": self.job_spec_on_input(
            **{"run.max_steps": -1})}, expect=422)
        self.assertEqual(a.json()["error"]["details"]["field"], "run.max_steps")
        spec = self.job_spec_on_input()
        spec["packing"]["input"] = "in-" + "0" * 32
        self.call("POST", "/v1/jobs", body={"spec": spec}, expect=404)

    def test_03_follow_the_job_to_its_end(self):
        job_id = self.ids["job"]
        stream = EventStream(self.d, job_id)
        try:
            self.assertEqual(stream.status, 200)
            self.assertEqual(stream.headers["content-type"].split(";")[0], "text/event-stream")
            self.answered.setdefault(("get", "/v1/jobs/{id}/events"), set()).add(200)
            events = stream.until_end()
        finally:
            stream.close()
        kinds = [e.get("event") for e in events]
        self.assertTrue(kinds, "no events")
        self.assertEqual(kinds[0], "state", kinds)
        self.assertEqual(kinds[-1], "end", kinds)
        self.assertIn("progress", kinds)
        self.assertIn("series", kinds)
        self.assertEqual(set(SSE_EVENTS), {"state", "progress", "series", "end"})
        self.assertLessEqual(set(kinds), set(SSE_EVENTS))
        ids = [int(e["id"]) for e in events]
        self.assertEqual(ids, list(range(ids[0], ids[0] + len(ids))))
        for e in events:
            with self.subTest(event=e["event"], id=e["id"]):
                data = json.loads(e["data"])
                self.assertEqual(schema_errors(data, SSE_EVENTS[e["event"]]), [])
        end = json.loads(events[-1]["data"])
        self.assertEqual(end["state"], "succeeded", end.get("error"))
        self.ids["series_events"] = [json.loads(e["data"]) for e in events
                                     if e["event"] == "series"]
        # An ended job's stream: its samples, then its end, at once.
        stream = EventStream(self.d, job_id, timeout=30)
        try:
            again = stream.until_end()
        finally:
            stream.close()
        self.assertEqual([e["event"] for e in again][-1], "end")
        self.assertLessEqual({e["event"] for e in again}, {"series", "end"})

    def test_04_the_ended_job(self):
        job_id = self.ids["job"]
        job = self.call("GET", "/v1/jobs/{id}", {"id": job_id}, expect=200).json()
        self.assertEqual(job["state"], "succeeded")
        self.assertEqual(job["summary"]["job_id"], job_id)
        self.call("POST", "/v1/jobs/{id}/cancel", {"id": job_id}, expect=409)
        page = self.call("GET", "/v1/jobs", expect=200).json()
        self.assertEqual([j["id"] for j in page["jobs"]], [job_id])
        page = self.call("GET", "/v1/jobs", query={"state": "succeeded", "name": "cylinder",
                                                   "since": "2000-01-01T00:00:00Z",
                                                   "limit": "1"}, expect=200).json()
        self.assertEqual(len(page["jobs"]), 1)
        self.assertIsNone(page["next_cursor"])
        for bad in ({"limit": "0"}, {"limit": "abc"}, {"limit": "10001"}, {"cursor": "x"},
                    {"state": "sleeping"}, {"since": "yesterday"}, {"colour": "red"}):
            with self.subTest(query=bad):
                self.call("GET", "/v1/jobs", query=bad, expect=400)

    def test_05_files(self):
        job_id = self.ids["job"]
        files = self.call("GET", "/v1/jobs/{id}/files", {"id": job_id}, expect=200).json()
        names = [f["name"] for f in files["files"]]
        self.assertIn("result.h5", names)
        self.assertIn("summary.json", names)
        t = "/v1/jobs/{id}/files/{name}"
        for f in files["files"]:
            with self.subTest(file=f["name"]):
                v = {"id": job_id, "name": f["name"]}
                a = self.call("GET", t, v, expect=200)
                self.assertEqual(hashlib.sha256(a.body).hexdigest(), f["sha256"])
                self.assertEqual(a.headers["accept-ranges"], "bytes")
                h = self.call("HEAD", t, v, expect=200)
                self.assertEqual(int(h.headers["content-length"]), f["size"])
                self.assertEqual(h.headers["etag"], a.headers["etag"])
        v = {"id": job_id, "name": "result.h5"}
        a = self.call("GET", t, v, headers={"Range": "bytes=0-9"}, expect=206)
        self.assertEqual(len(a.body), 10)
        self.assertEqual(a.body[:8], b"\x89HDF\r\n\x1a\n")
        self.assertRegex(a.headers["content-range"], r"^bytes 0-9/[0-9]+$")
        a = self.call("GET", t, v, headers={"Range": "bytes=-4"}, expect=206)
        self.assertEqual(len(a.body), 4)
        self.call("HEAD", t, v, headers={"Range": "bytes=10-"}, expect=206)
        a = self.call("GET", t, v, headers={"Range": "bytes=999999999-"}, expect=416)
        self.assertRegex(a.headers["content-range"], r"^bytes \*/[0-9]+$")
        self.call("HEAD", t, v, headers={"Range": "bytes=999999999-"}, expect=416)
        for name in ("checkpoint.bin", "worker.stderr", "../demd.db"):
            with self.subTest(name=name):
                a = self.call("GET", t, {"id": job_id, "name": name}, expect=400)
                self.assertEqual(a.json()["error"]["code"], "bad_file")
                # The message names the files there are.
                for f in DOC["components"]["schemas"]["JobFileName"]["enum"]:
                    self.assertIn(f, a.json()["error"]["message"])

    def test_06_series(self):
        job_id = self.ids["job"]
        t = "/v1/jobs/{id}/series"
        s = self.call("GET", t, {"id": job_id}, expect=200).json()
        job = self.d.request("GET", target_of("/v1/jobs/{id}", {"id": job_id})).json()
        steps = s["step"]
        self.assertGreater(len(steps), 10)
        self.assertEqual(steps, sorted(set(steps)))
        self.assertEqual(steps[0], 0)
        self.assertEqual(steps[-1], job["summary"]["steps"])
        every = set(DOC["components"]["schemas"]["Series"]["properties"])
        self.assertEqual(set(s), every, "all the fields by default")
        for k, v in s.items():
            self.assertEqual(len(v), len(steps), k)
        self.assertEqual(set(s["stage"]), {0})
        # fields, since, limit.
        part = self.call("GET", t, {"id": job_id}, {"fields": "kinetic_energy,time,step",
                                                    "since": str(steps[4]), "limit": "3"},
                         expect=200).json()
        self.assertEqual(set(part), {"step", "time", "kinetic_energy"})
        self.assertEqual(part["step"], steps[5:8])
        self.assertEqual(part["time"], s["time"][5:8])
        tail = self.call("GET", t, {"id": job_id}, {"since": str(steps[-1])}, expect=200).json()
        self.assertEqual(tail["step"], [])
        only = self.call("GET", t, {"id": job_id}, {"fields": "step", "limit": "2"},
                         expect=200).json()
        self.assertEqual(only, {"step": steps[:2]})
        for bad in ({"fields": "time,colour"}, {"fields": ""}, {"since": "x"}, {"since": "-1"},
                    {"limit": "0"}, {"colour": "red"}):
            with self.subTest(query=bad):
                a = self.call("GET", t, {"id": job_id}, bad, expect=400)
                self.assertEqual(a.json()["error"]["code"], "invalid_params")
        # The series events of the stream carried the same samples.
        events = self.ids.get("series_events", [])
        streamed = [x for e in events for x in e["step"]]
        self.assertEqual(streamed, steps)
        for k in s:
            self.assertEqual([x for e in events for x in e[k]], s[k], k)

    def test_07_analysis(self):
        job_id = self.ids["job"]
        an = self.call("GET", "/v1/jobs/{id}/analysis", {"id": job_id}, expect=200).json()
        self.assertIn("stress", an)  # analysis.stress is on by default
        job = self.d.request("GET", target_of("/v1/jobs/{id}", {"id": job_id})).json()
        head = job["summary"]["analysis"]
        self.assertAlmostEqual(an["packing_fraction"]["final"], head["packing_fraction_final"])
        self.assertAlmostEqual(an["stress"]["pressure"], head["pressure"])
        self.assertEqual(an["rdf"]["peaks"], head["g_peaks"])
        self.assertAlmostEqual(an["coordination"]["mean_interior"],
                               head["contact_number_interior"])
        flat = [x for row in an["stress"]["sigma"] for x in row]
        for x, y in zip(flat, head["stress"]):
            self.assertAlmostEqual(x, y)

    def test_08_sweep_and_the_queue(self):
        base = self.job_spec_on_input()
        body = {"spec": base, "parameters": {"run.sample_every": [100, 200]},
                "name": "openapi-sweep",
                "idempotency_key": "openapi-sweep-1"}
        sweep = self.call("POST", "/v1/sweeps", body=body, expect=201).json()
        self.assertEqual(sweep["size"], 2)
        sid = self.ids["sweep"] = sweep["id"]
        self.ids["sweep_jobs"] = [j["id"] for j in sweep["jobs"]]
        self.assertEqual(self.call("POST", "/v1/sweeps", body=body, expect=200).json()["id"], sid)
        self.call("POST", "/v1/sweeps", body=dict(body, priority=2), expect=409)
        self.call("POST", "/v1/sweeps", body=dict(body, idempotency_key=None,
                                                  parameters={"run.sample_every": []}), expect=400)
        self.call("POST", "/v1/sweeps", body={"spec": base, "parameters": {"model.mu": [-1.0]}},
                  expect=422)
        self.call("POST", "/v1/sweeps", body=b"[", expect=400)
        # Jobs behind the sweep: one is deleted while it waits (its watchers hear of it), one
        # is cancelled, then deleted.
        waiting = self.call("POST", "/v1/jobs", body={"spec": base, "priority": -1},
                            expect=201).json()["id"]
        queued = self.call("POST", "/v1/jobs", body={"spec": base, "priority": -1},
                           expect=201).json()["id"]
        empty = self.call("GET", "/v1/jobs/{id}/series", {"id": queued}, expect=200).json()
        self.assertEqual(empty["step"], [])
        stream = EventStream(self.d, waiting, timeout=30)
        try:
            first = stream.next_event()
            self.assertEqual(first["event"], "state")
            self.assertEqual(json.loads(first["data"])["state"], "queued")
            a = self.call("DELETE", "/v1/jobs/{id}", {"id": waiting}, expect=200)
            self.assertEqual(a.json(), {"id": waiting, "deleted": True, "state": "queued"})
            rest = stream.until_end()
        finally:
            stream.close()
        end = json.loads(rest[-1]["data"])
        self.assertEqual(rest[-1]["event"], "end")
        self.assertEqual(schema_errors(end, SSE_EVENTS["end"]), [])
        self.assertEqual((end["deleted"], end["state"]), (True, "queued"))
        # While a job of the sweep runs: deleting it, or the sweep, is refused.
        def running():
            s = self.d.request("GET", target_of("/v1/sweeps/{id}", {"id": sid})).json()
            return next((j["id"] for j in s["jobs"] if j["state"] == "running"), None)
        run_id = self.wait_for("a running job of the sweep", running, every=0.05)
        self.call("DELETE", "/v1/jobs/{id}", {"id": run_id}, expect=409)
        self.call("DELETE", "/v1/sweeps/{id}", {"id": sid}, expect=409)
        self.call("GET", "/v1/jobs/{id}/series", {"id": run_id})
        self.call("GET", "/v1/jobs/{id}/analysis", {"id": run_id}, expect=404)
        a = self.call("POST", "/v1/jobs/{id}/cancel", {"id": queued}, expect=200)
        self.assertEqual(a.json()["state"], "cancelled")
        self.call("POST", "/v1/jobs/{id}/cancel", {"id": queued}, expect=200)
        a = self.call("DELETE", "/v1/jobs/{id}", {"id": queued}, expect=200)
        self.assertEqual(a.json(), {"id": queued, "deleted": True, "state": "cancelled"})
        self.call("GET", "/v1/jobs/{id}", {"id": queued}, expect=404)
        # Lists.
        page = self.call("GET", "/v1/sweeps", expect=200).json()
        self.assertEqual([s["id"] for s in page["sweeps"]], [sid])
        self.call("GET", "/v1/sweeps", query={"limit": "1"}, expect=200)
        for bad in ({"limit": "0"}, {"cursor": "x"}, {"state": "running"}):
            with self.subTest(query=bad):
                self.call("GET", "/v1/sweeps", query=bad, expect=400)
        page = self.call("GET", "/v1/jobs", query={"sweep": sid, "limit": "1"},
                         expect=200).json()
        self.assertIsNotNone(page["next_cursor"])
        page2 = self.call("GET", "/v1/jobs", query={"sweep": sid, "limit": "1",
                                                    "cursor": page["next_cursor"]},
                          expect=200).json()
        self.assertEqual(len(page2["jobs"]), 1)
        self.assertNotEqual(page2["jobs"][0]["id"], page["jobs"][0]["id"])
        # To its end.
        def ended():
            s = self.d.request("GET", target_of("/v1/sweeps/{id}", {"id": sid})).json()
            return s if s["state"] not in ("queued", "running") else None
        self.wait_for("the sweep's end", ended, every=0.3)
        sweep = self.call("GET", "/v1/sweeps/{id}", {"id": sid}, expect=200).json()
        self.assertEqual(sweep["state"], "succeeded")
        self.assertEqual(sweep["counts"]["succeeded"], 2)
        a = self.call("GET", "/v1/sweeps/{id}/table.csv", {"id": sid}, expect=200)
        lines = a.body.decode().split("\r\n")
        self.assertEqual(lines[0].split(",")[:3], ["run.sample_every", "id", "state"])
        self.assertEqual(len([x for x in lines if x]), 3)
        a = self.call("POST", "/v1/sweeps/{id}/cancel", {"id": sid}, expect=200)
        self.assertEqual(a.json()["state"], "succeeded")

    def test_09_unknown_ids(self):
        values = {"id": "0123456789abcdef", "name": "summary.json"}
        for template, method, op, item in operations():
            if "{id}" not in template or not template.startswith("/v1/"):
                continue
            v = dict(values)
            if template.startswith("/v1/sweeps/"):
                v["id"] = "sw-0123456789abcdef"
            for vid in (v["id"], "no such id!"):
                with self.subTest(operation=method + " " + template, id=vid):
                    a = self.call(method.upper(), template, dict(v, id=vid), expect=404)
                    if method != "head":
                        self.assertEqual(a.json()["error"]["code"], "not_found")

    def test_10_dashboard(self):
        a = self.call("GET", "/", expect=200)
        page = a.body.decode()
        self.assertIn("<html", page.lower())
        assets = sorted(set(re.findall(r"""["'(]/dashboard/([A-Za-z0-9._-]+)""", page)))
        for name in assets:
            with self.subTest(asset=name):
                self.call("GET", "/dashboard/{name}", {"name": name}, expect=200)
        self.assertEqual(assets, ["app.js", "favicon.svg", "style.css"])
        self.call("GET", "/", headers={"If-None-Match": a.headers["etag"]}, expect=304)
        self.call("GET", "/dashboard/{name}", {"name": "no-such-asset.js"}, expect=404)
        self.call("GET", "/dashboard/{name}", {"name": "index.html"}, expect=200)
        self.call("GET", "/jobs/{id}", {"id": self.ids["job"]}, expect=200)
        self.call("GET", "/sweeps/{id}", {"id": self.ids["sweep"]}, expect=200)

    def test_11_methods_not_allowed(self):
        values = {"id": self.ids["job"], "name": "summary.json"}
        for template, item in DOC["paths"].items():
            documented = {m.upper() for m in METHODS if m in item}
            sweep = template.startswith("/v1/sweeps/") or template.startswith("/sweeps/")
            v = dict(values, id=self.ids["sweep"]) if sweep else values
            if template == "/dashboard/{name}":
                v = dict(v, name="x")
            for method in ["GET", "POST", "DELETE", "PUT", "PATCH"]:
                if method in documented:
                    continue
                with self.subTest(route=template, method=method):
                    a = self.d.request(method, target_of(template, v))
                    self.assertEqual(a.status, 405, a.body[:300])
                    self.assertEqual(schema_errors(a.json(), component("Error")), [])
                    self.assertEqual(a.json()["error"]["code"], "method_not_allowed")
                    allow = {m.strip() for m in a.headers.get("allow", "").split(",")}
                    self.assertEqual(allow, documented, "Allow header")
                    self.assertEqual(a.json()["error"]["details"]["allow"], a.headers["allow"])
        a = self.d.request("GET", "/v1/no-such-route")
        self.assertEqual(a.status, 404)
        self.assertEqual(a.json()["error"]["code"], "method_not_found")

    def test_11b_head_answers_have_no_body(self):
        # RFC 9110 9.3.2: a HEAD answer, an error too, ends with its headers; a body after them
        # would be read as the start of the next answer on a kept-alive connection.
        t = target_of("/v1/jobs/{id}/files/{name}", {"id": self.ids["job"],
                                                      "name": "log.txt"})
        for target, status in ((t, 200), (t.replace(self.ids["job"], "0123456789abcdef"), 404),
                               (t.replace("log.txt", "checkpoint.bin"), 400),
                               ("/v1/health", 405)):
            with self.subTest(target=target):
                with socket.create_connection((self.d.host, self.d.port), timeout=10) as sock:
                    sock.sendall(("HEAD %s HTTP/1.1\r\nHost: demd\r\n\r\n" % target).encode())
                    data = b""
                    while b"\r\n\r\n" not in data:
                        chunk = sock.recv(65536)
                        self.assertTrue(chunk, "closed before the headers")
                        data += chunk
                    head, _, extra = data.partition(b"\r\n\r\n")
                    self.assertTrue(head.startswith(b"HTTP/1.1 %d " % status), head[:40])
                    sock.settimeout(0.5)
                    try:
                        extra += sock.recv(65536)
                    except socket.timeout:
                        pass
                    self.assertEqual(extra, b"", "bytes after the headers of a HEAD answer")

    def test_11c_query_parameters(self):
        # A route that takes query parameters refuses another one, naming those it takes: the
        # documented ones.
        values = {"id": self.ids["job"], "name": "summary.json"}
        for template, method, op, item in operations():
            documented = [n for (n, where), _ in operation_parameters(item, op).items()
                          if where == "query"]
            if not documented:
                continue
            with self.subTest(operation=method.upper() + " " + template):
                a = self.call(method.upper(), template, values, {"bogus": "1"},
                              body=b"" if method == "post" else None, expect=400)
                e = a.json()["error"]
                self.assertEqual((e["code"], e["details"].get("field")),
                                 ("invalid_params", "bogus"))
                m = re.search(r"\(expected: ([^)]*)\)", e["message"])
                self.assertIsNotNone(m, e["message"])
                self.assertEqual(sorted(x.strip() for x in m.group(1).split(",")),
                                 sorted(documented))

    def test_12_delete(self):
        sid = self.ids["sweep"]
        a = self.call("DELETE", "/v1/sweeps/{id}", {"id": sid}, expect=200)
        self.assertEqual(a.json(), {"id": sid, "deleted": True, "jobs": 2})
        self.call("GET", "/v1/sweeps/{id}", {"id": sid}, expect=404)
        a = self.call("DELETE", "/v1/jobs/{id}", {"id": self.ids["job"]}, expect=200)
        self.assertEqual(a.json()["state"], "succeeded")

    def test_99_every_documented_route_was_answered(self):
        documented = {(m, t) for t, m, _, _ in operations()}
        missing = sorted(documented - set(self.answered))
        self.assertEqual(missing, [], "documented routes never requested")
        for (method, template), statuses in sorted(self.answered.items()):
            with self.subTest(route=method.upper() + " " + template):
                self.assertTrue(any(200 <= s < 300 for s in statuses),
                                "never answered with success: %s" % sorted(statuses))


@unittest.skipUnless(HAVE_BINARIES, "no demd / dem-worker (set DEMD_BIN, DEM_WORKER_BIN)")
class TokenAndCorsAsDocumented(unittest.TestCase):
    """With a token-file: every route but those with security: [] answers 401 without it. With
    cors-origin: each route's preflight names its documented methods."""

    TOKEN = "openapi-test-token-0123456789abcdef"
    ORIGIN = "http://lab.example.org"

    @classmethod
    def setUpClass(cls):
        cls.d = Demd(token=cls.TOKEN, extra_args=["--cors-origin", cls.ORIGIN])

    @classmethod
    def tearDownClass(cls):
        cls.d.stop()

    def test_without_the_token(self):
        values = {"id": "0123456789abcdef", "name": "summary.json"}
        for template, method, op, item in operations():
            public = op.get("security") == []
            v = dict(values, name="x") if template == "/dashboard/{name}" else values
            target = target_of(template, v)
            body = b"{}" if method == "post" else None
            for auth in (None, "Bearer wrong-token-0123456789", "Basic b3BlbmFwaQ=="):
                with self.subTest(route=method.upper() + " " + template, auth=auth):
                    headers = {"Authorization": auth} if auth else {}
                    a = self.d.request(method.upper(), target, body=body, headers=headers,
                                       token=False)
                    if public:
                        self.assertNotEqual(a.status, 401)
                        continue
                    self.assertEqual(a.status, 401, a.body[:300])
                    self.assertIn("401", op["responses"])
                    self.assertEqual(a.headers.get("www-authenticate"), 'Bearer realm="demd"')
                    if method != "head":
                        self.assertEqual(schema_errors(a.json(), component("Error")), [])
                        self.assertEqual(a.json()["error"]["code"], "unauthorized")
        a = self.d.request("GET", "/v1/jobs")
        self.assertEqual(a.status, 200, a.body[:300])
        self.assertEqual(schema_errors(a.json(), component("JobList")), [])


    def test_cors(self):
        values = {"id": "0123456789abcdef", "name": "summary.json"}
        for template, item in DOC["paths"].items():
            documented = {m.upper() for m in METHODS if m in item}
            with self.subTest(route=template):
                a = self.d.request("OPTIONS", target_of(template, values), token=False,
                                   headers={"Origin": self.ORIGIN,
                                            "Access-Control-Request-Method": "GET"})
                self.assertEqual(a.status, 204, a.body[:300])
                allow = {m.strip() for m in
                         a.headers.get("access-control-allow-methods", "").split(",")}
                self.assertEqual(allow, documented)
                self.assertIn("authorization",
                              a.headers.get("access-control-allow-headers", "").lower())
        a = self.d.request("GET", "/v1/jobs", headers={"Origin": self.ORIGIN})
        self.assertEqual(a.status, 200)
        self.assertEqual(a.headers.get("access-control-allow-origin"), self.ORIGIN)
        a = self.d.request("GET", "/v1/jobs", headers={"Origin": "http://elsewhere.example"})
        self.assertNotIn("access-control-allow-origin", a.headers)
        a = self.d.request("OPTIONS", "/v1/jobs", token=False,
                           headers={"Origin": "http://elsewhere.example"})
        self.assertEqual(a.status, 405)


if __name__ == "__main__":
    unittest.main()
