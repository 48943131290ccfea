#!/usr/bin/env python3
"""Real answers of a live specl2d against schema/openapi.yaml.

test_openapi.py checks the file's structure and that it documents the
route table; this starts the daemon (port 0, a temporary database, small
k_max), sends a success and the usual errors to every operation, and checks
each answer against the operation's response for its status (or `default`):
the status is documented, the Content-Type is one the response lists, a JSON
body validates against the response schema (python3-jsonschema; OpenAPI's
`nullable` becomes a null type) and has no field the schema leaves out, the
headers the response documents are present (Location of a 202), every error
is the envelope with X-Request-Id = request_id, a 405 has Allow, and a 503
or a 409 shape_not_ready has Retry-After. TAP on stdout.
Environment: SPECL2D (the daemon), SL2_TEST_DATA (tests/data).
"""
import copy
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
import warnings

import jsonschema
import yaml

warnings.simplefilter('ignore', DeprecationWarning)  # RefResolver in jsonschema >= 4.18

root = sys.argv[1]
n = 0
failed = 0


def ok(cond, what, diag=None):
    global n, failed
    n += 1
    print(('ok' if cond else 'not ok') + ' %d - %s' % (n, what))
    if not cond:
        failed += 1
        for d in diag or []:
            print('#   ' + d)


def openapi_to_jsonschema(node):
    """OpenAPI 3.0's `nullable: true` as JSON Schema (draft 4) null types."""
    if isinstance(node, dict):
        out = {k: openapi_to_jsonschema(v) for k, v in node.items()}
        if out.pop('nullable', False):
            if 'type' in out:
                out['type'] = [out['type'], 'null']
            if 'enum' in out:
                out['enum'] = out['enum'] + [None]
        return out
    if isinstance(node, list):
        return [openapi_to_jsonschema(v) for v in node]
    return node


doc = openapi_to_jsonschema(yaml.safe_load(open(root + '/schema/openapi.yaml')))
resolver = jsonschema.RefResolver.from_schema(doc)


def deref(node):
    while isinstance(node, dict) and '$ref' in node:
        node = resolver.resolve(node['$ref'])[1]
    return node


def operation(method, path):
    """(template, operation) documenting METHOD PATH, or (template, None)."""
    for tmpl, item in doc['paths'].items():
        if re.match('^' + re.sub(r'\{[^}]+\}', '[^/]+', tmpl) + '$', path):
            return tmpl, item.get('get' if method == 'HEAD' else method.lower())
    return None, None


def undocumented(schema, obj, where, out):
    """fields of obj that schema's properties leave out (an integrator's
    client generated from the file would not know them)"""
    schema = deref(schema)
    if isinstance(obj, dict) and 'properties' in schema:
        for k, v in obj.items():
            if k not in schema['properties']:
                out.append('undocumented field %s%s' % (where, k))
            else:
                undocumented(schema['properties'][k], v, where + k + '.', out)
    elif isinstance(obj, list) and 'items' in schema:
        for v in obj:
            undocumented(schema['items'], v, where + '[].', out)


# ---- the daemon
specl2d = os.environ['SPECL2D']
data = os.environ['SL2_TEST_DATA']
tmp = tempfile.mkdtemp(prefix='specl2d_openapi.')
with open(tmp + '/conf', 'w') as f:
    f.write('k_max = 12\nworkers = 2\nlog_level = warn\n')
daemon = None
url = None


def start():
    global daemon, url
    if os.path.exists(tmp + '/port'):
        os.unlink(tmp + '/port')
    daemon = subprocess.Popen([specl2d, '--db', tmp + '/db', '--listen', '127.0.0.1:0', '--port-file',
                               tmp + '/port', '--config', tmp + '/conf'],
                              stdout=subprocess.DEVNULL, stderr=open(tmp + '/stderr', 'a'))
    for _ in range(200):
        if os.path.exists(tmp + '/port') and os.path.getsize(tmp + '/port') > 0:
            break
        if daemon.poll() is not None:
            break
        time.sleep(0.05)
    else:
        pass
    if daemon.poll() is not None or not os.path.exists(tmp + '/port'):
        print('Bail out! specl2d did not start')
        sys.exit(1)
    url = 'http://127.0.0.1:' + open(tmp + '/port').read().strip()


def stop():
    daemon.terminate()
    daemon.wait(30)


def call(method, path, body=None, headers=None):
    r = urllib.request.Request(url + path, data=body, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(r, timeout=120) as resp:
            return resp.status, resp.headers, resp.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers, e.read()


def check(method, path, body=None, headers=None, want=None):
    """send, validate against the documented response; returns (status, JSON or bytes)"""
    if isinstance(body, (dict, list)):
        body = json.dumps(body).encode()
    elif isinstance(body, str):
        body = body.encode()
    st, hd, data = call(method, path, body, headers)
    probs = []
    if want is not None and st != want:
        probs.append('status %d, not %d' % (st, want))
    tmpl, op = operation(method, path.split('?')[0])
    if op is not None:
        resp = op['responses'].get(str(st)) or op['responses'].get('default')
        if resp is None:
            probs.append('status %d is not documented for %s %s' % (st, method, tmpl))
    elif st >= 400:
        resp = doc['components']['responses']['Error']  # unknown routes: the envelope
    else:
        resp = None
        probs.append('a %d for an operation the file does not document' % st)
    resp = deref(resp) if resp else None
    ctype = (hd.get('Content-Type') or '').split(';')[0].strip()
    obj = None
    if resp is not None:
        content = resp.get('content') or {}
        if content and method != 'HEAD':
            if ctype not in content:
                probs.append('Content-Type %r is not one of %s' % (ctype, sorted(content)))
            elif ctype == 'application/json':
                try:
                    obj = json.loads(data)
                except ValueError as e:
                    probs.append('the body is not JSON: %s' % e)
                else:
                    v = jsonschema.Draft4Validator(content[ctype]['schema'], resolver=resolver)
                    for e in sorted(v.iter_errors(obj), key=str):
                        probs.append('schema: %s at /%s' % (e.message[:160], '/'.join(map(str, e.path))))
                    undocumented(content[ctype]['schema'], obj, '', probs)
        elif method == 'HEAD' and data:
            probs.append('HEAD answered a body')
        for h in resp.get('headers') or {}:
            if h == 'Location' and not hd.get('Location'):
                probs.append('no Location header')
    if st >= 400 and method != 'HEAD' and isinstance(obj, dict) and 'error' in obj:
        if hd.get('X-Request-Id') != obj['error'].get('request_id'):
            probs.append('X-Request-Id %r != request_id %r' % (hd.get('X-Request-Id'), obj['error'].get('request_id')))
        code = obj['error'].get('code')
        if (st == 503 or code == 'shape_not_ready') and not hd.get('Retry-After'):
            probs.append('a %d %s without Retry-After' % (st, code))
    if st == 405 and not hd.get('Allow'):
        probs.append('a 405 without Allow')
    what = '%s %s -> %d' % (method, re.sub(r'[0-9a-f]{32}', 'JOB', re.sub(r'[0-9a-f]{64}', 'ID', path))[:80], st)
    if obj is not None and st >= 400:
        what += ' ' + str(obj.get('error', {}).get('code'))
    ok(not probs, what, probs)
    return st, obj if obj is not None else data


def wait_ready(ids):
    for _ in range(600):
        states = [call('GET', '/v1/shapes/' + i)[2] for i in ids]
        states = [json.loads(s)['status'] for s in states]
        if all(s in ('ready', 'failed') for s in states):
            return states
        time.sleep(0.1)
    return states


try:
    start()
    ico = open(data + '/valid/icosphere_320.off', 'rb').read()
    st, up = check('POST', '/v1/shapes?name=ico&label=sphere', ico, want=202)
    A = up['id'] if isinstance(up, dict) else ''
    st, up = check('POST', '/v1/shapes?name=small&label=sphere', open(data + '/valid/icosphere_80.obj', 'rb').read(), want=202)
    B = up['id'] if isinstance(up, dict) else ''
    st, up = check('POST', '/v1/shapes?name=cube&label=box', open(data + '/valid/cube_quads.off', 'rb').read(), want=202)
    C = up['id'] if isinstance(up, dict) else ''
    ok(wait_ready([A, B, C]) == ['ready'] * 3, 'the three shapes are ready')
    Z = '0' * 64
    JZ = '0' * 32

    # ---- operations
    check('GET', '/v1/health', want=200)
    check('HEAD', '/v1/health', want=200)
    check('GET', '/metrics', want=200)
    # shapes
    check('POST', '/v1/shapes?name=again', ico, want=200)
    check('POST', '/v1/shapes', b'', want=400)
    check('POST', '/v1/shapes', b'not a mesh', want=400)
    check('POST', '/v1/shapes?bogus=1', ico, want=400)
    check('POST', '/v1/shapes', b'OFF\n6 2 0\n0 0 0\n1 0 0\n0 1 0\n5 5 5\n6 5 5\n5 6 5\n3 0 1 2\n3 3 4 5\n',
          want=422)  # two parts
    check('POST', '/v1/shapes', ico, {'Content-Type': 'multipart/form-data; boundary=x'}, want=415)
    check('GET', '/v1/shapes', want=200)
    check('GET', '/v1/shapes?label=sphere&status=ready&limit=1', want=200)
    st, page = check('GET', '/v1/shapes?limit=2', want=200)
    if isinstance(page, dict) and page.get('next_cursor'):
        check('GET', '/v1/shapes?limit=2&cursor=' + page['next_cursor'], want=200)
    check('GET', '/v1/shapes?offset=1&limit=1000', want=200)
    for q in ('limit=0', 'limit=1001', 'offset=-1', 'cursor=x', 'status=done', 'limit=1&limit=2'):
        check('GET', '/v1/shapes?' + q, want=400)
    check('GET', '/v1/shapes/' + A, want=200)
    check('HEAD', '/v1/shapes/' + A, want=200)
    check('GET', '/v1/shapes/' + Z, want=404)
    check('GET', '/v1/shapes/nothex', want=404)
    check('PATCH', '/v1/shapes/' + A, {'label': 'ball'}, want=200)
    check('PATCH', '/v1/shapes/' + A, {}, want=400)
    check('PATCH', '/v1/shapes/' + A, {'colour': 'red'}, want=400)
    check('PATCH', '/v1/shapes/' + Z, {'name': 'x'}, want=404)
    check('GET', '/v1/shapes/%s/eigen?k=3' % A, want=200)
    check('GET', '/v1/shapes/%s/eigen?k=2&vectors=1' % A, want=200)
    check('GET', '/v1/shapes/%s/eigen?k=2' % A, headers={'Accept': 'application/octet-stream'}, want=200)
    check('GET', '/v1/shapes/%s/eigen?k=0' % A, want=400)
    check('GET', '/v1/shapes/%s/eigen' % Z, want=404)
    check('GET', '/v1/shapes/%s/spectrum' % A, want=200)
    check('GET', '/v1/shapes/%s/spectrum' % Z, want=404)
    check('GET', '/v1/shapes/%s/export?color=eigenfunction:2' % A, want=200)
    check('GET', '/v1/shapes/%s/export?color=nope' % A, want=400)
    check('POST', '/v1/shapes/%s/export' % A, {'color': 'labels', 'labels': [1] * 162}, want=200)
    check('POST', '/v1/shapes/%s/export' % A, {'color': 'labels'}, want=400)
    # compute
    check('POST', '/v1/distance', {'a': A, 'b': B, 'n': 6}, want=200)
    check('POST', '/v1/distance', {'a': A, 'b': B, 'n': 6}, want=200)  # cached
    check('POST', '/v1/distance', {'a': A, 'b': B, 'n': 8, 'cutoff': 0.0}, want=200)
    check('POST', '/v1/distance', {'a': A, 'b': B, 'n': 100}, want=400)
    check('POST', '/v1/distance', {'a': A, 'b': C, 'n': 10}, want=400)  # the cube holds 6
    check('POST', '/v1/distance', {'a': A, 'b': Z, 'n': 6}, want=404)
    check('POST', '/v1/distance', {'a': A}, want=400)
    check('POST', '/v1/distance', '{"a":', want=400)
    check('POST', '/v1/nearest', {'shape': A, 'k': 2, 'n': 6}, want=200)
    check('POST', '/v1/nearest?k=2&n=6', open(data + '/valid/icosphere_80_ascii.ply', 'rb').read(), want=200)
    check('POST', '/v1/nearest', {'shape': A, 'k': 0}, want=400)
    check('POST', '/v1/nearest', {'shape': Z, 'n': 6}, want=404)
    check('POST', '/v1/map', {'source': A, 'target': B, 'n': 6}, want=200)
    check('POST', '/v1/map', {'source': A, 'target': B, 'n': 6}, {'Accept': 'text/csv'}, want=200)
    check('POST', '/v1/map', {'source': A}, want=400)
    check('POST', '/v1/sulci', {'template': A, 'labels': [i % 3 for i in range(162)], 'target': B, 'n': 6},
          want=200)
    check('POST', '/v1/sulci', {'template': A, 'labels': [1], 'target': B, 'n': 6}, want=400)
    # jobs
    st, job = check('POST', '/v1/jobs', {'type': 'matrix', 'shapes': [A, B], 'n': 6}, want=202)
    J = job.get('id', JZ) if isinstance(job, dict) else JZ
    for _ in range(600):
        if json.loads(call('GET', '/v1/jobs/' + J)[2]).get('status') not in ('queued', 'running'):
            break
        time.sleep(0.1)
    check('GET', '/v1/jobs/' + J, want=200)
    check('GET', '/v1/jobs', want=200)
    check('GET', '/v1/jobs?status=done&limit=1', want=200)
    check('GET', '/v1/jobs?limit=0', want=400)
    check('GET', '/v1/jobs/%s/mds?dims=2' % J, want=200)
    check('GET', '/v1/jobs/%s/evaluation' % J, want=200)
    check('DELETE', '/v1/jobs/' + J, want=409)
    check('GET', '/v1/jobs/' + JZ, want=404)
    check('POST', '/v1/jobs', {'type': 'matrix', 'label': 'nolabel'}, want=400)
    # a form or another media type is 415, as on every JSON endpoint
    check('POST', '/v1/jobs', {'type': 'matrix', 'shapes': [A, B], 'n': 6},
          {'Content-Type': 'multipart/form-data; boundary=x'}, want=415)
    check('POST', '/v1/jobs', {'type': 'matrix', 'shapes': [A, B], 'n': 6}, {'Content-Type': 'application/xml'},
          want=415)
    # routing
    check('PUT', '/v1/shapes', want=405)
    check('DELETE', '/v1/health', want=405)
    check('GET', '/v1/nowhere', want=404)
    check('HEAD', '/v1/nowhere', want=404)
    st, hd, body = call('OPTIONS', '/v1/shapes/' + A)
    ok(st == 204 and 'PATCH' in (hd.get('Allow') or '') and body == b'', 'OPTIONS: 204 with Allow, no body')
    # deletes
    check('DELETE', '/v1/shapes/' + C, want=200)
    check('DELETE', '/v1/shapes/' + C, want=404)
    check('GET', '/v1/shapes/' + C, want=404)
finally:
    if daemon is not None and daemon.poll() is None:
        stop()
    if failed == 0:
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        print('# kept %s for inspection' % tmp)
print('1..%d' % n)
sys.exit(1 if failed else 0)
