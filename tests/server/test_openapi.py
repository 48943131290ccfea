#!/usr/bin/env python3
"""schema/openapi.yaml: valid YAML with the OpenAPI 3 structure, every
$ref resolves, every operation answers with responses, and the documented
paths and methods are exactly the daemon's route table (server/http.c)."""
import glob
import re
import sys

import yaml

root = sys.argv[1]
n = 0
failed = 0


def ok(cond, what):
    global n, failed
    n += 1
    print(('ok' if cond else 'not ok') + ' %d - %s' % (n, what))
    if not cond:
        failed += 1


try:
    doc = yaml.safe_load(open(root + '/schema/openapi.yaml'))
    ok(True, 'openapi.yaml parses as YAML')
except Exception as e:  # noqa: BLE001
    ok(False, 'openapi.yaml parses as YAML: %s' % e)
    print('1..%d' % n)
    sys.exit(1)

ok(isinstance(doc, dict) and str(doc.get('openapi', '')).startswith('3.'), 'openapi: 3.x')
ok(isinstance(doc.get('info'), dict) and 'title' in doc['info'] and 'version' in doc['info'], 'info has title and version')
paths = doc.get('paths', {})
ok(isinstance(paths, dict) and len(paths) > 0, 'paths present')


def resolve(ref):
    assert ref.startswith('#/')
    node = doc
    for part in ref[2:].split('/'):
        node = node[part]
    return node


bad_refs = []


def walk(node, where):
    if isinstance(node, dict):
        for k, v in node.items():
            if k == '$ref':
                try:
                    resolve(v)
                except Exception:  # noqa: BLE001
                    bad_refs.append('%s -> %s' % (where, v))
            else:
                walk(v, where + '/' + str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            walk(v, '%s[%d]' % (where, i))


walk(doc, '')
ok(not bad_refs, 'every $ref resolves' + ('' if not bad_refs else ': ' + ', '.join(bad_refs)))

methods = {'get', 'post', 'put', 'delete', 'patch'}
documented = set()
no_resp = []
for p, item in paths.items():
    for m, op in item.items():
        if m in methods:
            documented.add((m.upper(), p))
            if not isinstance(op, dict) or not op.get('responses'):
                no_resp.append('%s %s' % (m, p))
ok(not no_resp, 'every operation has responses' + ('' if not no_resp else ': ' + ', '.join(no_resp)))

src = open(root + '/server/http.c').read()
table = src[src.index('const route g_routes[]'):]
table = table[:table.index('};')]
routes = set()
for m, pat in re.findall(r'\{"([A-Z]+)", "([^"]+)"', table):
    routes.add((m, re.sub(r'\*', '{id}', pat)))
ok(len(routes) >= 10, 'route table read from server/http.c (%d routes)' % len(routes))
ok(routes == documented, 'documented operations = route table' +
   ('' if routes == documented else ': missing %s, extra %s' % (sorted(routes - documented), sorted(documented - routes))))

err = doc['components']['schemas']['Error']['properties']['error']
ok(sorted(err['required']) == ['code', 'message', 'request_id', 'where'], 'error envelope fields')
# every code the daemon answers is in Error.code's list: the literals of
# server/*.c and the library's codes that apierr_from_sl2() passes through
codes = set()
for f in glob.glob(root + '/server/*.c'):
    codes |= set(re.findall(r'(?:http_error|apierr_set)\([^,;]+,\s*\d+,\s*"([a-z_]+)"', open(f).read()))
core = open(root + '/core/src/util.c').read()
core = core[core.index('sl2_status_name'):]
core = core[:core.index('}')]
codes |= set(re.findall(r'return "([a-z_]+)"', core)) - {'ok', 'unknown', 'io_error', 'canceled'}
listed = set(re.findall(r'[a-z_]+', err['properties']['code']['description']))
ok(len(codes) > 20 and codes <= listed, 'every error code the daemon answers is documented (%d)' % len(codes) +
   ('' if codes <= listed else ': missing %s' % sorted(codes - listed)))
print('1..%d' % n)
sys.exit(1 if failed else 0)
