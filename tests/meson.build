# Test suites: `meson test --suite unit`, `--suite readers`, `--suite eigen`, ...
tests_env = environment()
tests_env.set('SL2_DATA_DIR', data_dir)
tests_env.set('SL2_TEST_DATA', meson.current_source_dir() / 'data')
tests_env.set('OPENBLAS_NUM_THREADS', '1')

test_util = static_library('sl2test', 'unit/tap.c', include_directories: core_inc)
test_util_dep = declare_dependency(link_with: test_util, include_directories: include_directories('unit'))

unit_tests = {
  'error': {'src': 'unit/test_error.c', 'suite': 'unit'},
  'mesh': {'src': 'unit/test_mesh.c', 'suite': 'unit'},
  'store': {'src': 'unit/test_store.c', 'suite': 'unit'},
  'surface': {'src': 'unit/test_surface.c', 'suite': 'surface'},
  'surface_sulci': {'src': 'unit/test_surface_sulci.c', 'suite': 'surface'},
  'operator': {'src': 'unit/test_operator.c', 'suite': 'eigen', 'deps': [lapacke_dep, openblas_dep]},
  'readers': {'src': 'unit/test_readers.c', 'suite': 'readers', 'deps': [thread_dep, zlib_dep]},
  'embed': {'src': 'unit/test_embed.c', 'suite': 'match'},
  'match': {'src': 'unit/test_match.c', 'suite': 'match', 'deps': [thread_dep], 'timeout': 300},
  'fold': {'src': 'unit/test_fold.c', 'suite': 'match'},
  'invalid': {'src': 'unit/test_invalid.c', 'suite': 'readers'},
  'retrieval': {'src': 'unit/test_retrieval.c', 'suite': 'retrieval'},
  'eigen': {'src': 'unit/test_eigen.c', 'suite': 'eigen', 'deps': [lapacke_dep, openblas_dep]},
}
foreach name, t : unit_tests
  exe = executable('test_' + name, t['src'], dependencies: [sl2core_dep, test_util_dep, m_dep] + t.get('deps', []))
  test(name, exe, protocol: 'tap', suite: [t['suite']], env: tests_env,
       timeout: t.get('timeout', 120), is_parallel: t.get('parallel', true))
endforeach

# specl2d (server/): unit tests of its non-HTTP pieces, then the integration
# suite against the real daemon (tests/integration, bash + curl + jq).
if get_option('server')
  server_env = tests_env
  server_env.set('SPECL2D_CONF', meson.project_source_root() / 'etc' / 'specl2d.conf')
  test('server_base',
       executable('test_server_base', 'server/test_server_base.c',
                  # the shape cache too, with its two metrics counters stubbed
                  meson.project_source_root() / 'server' / 'cache.c',
                  dependencies: [specl2d_base_dep, test_util_dep]),
       protocol: 'tap', suite: ['unit', 'server'], env: server_env, timeout: 60)
  test('server_openapi', find_program('python3'),
       args: [files('server/test_openapi.py'), meson.project_source_root()],
       protocol: 'tap', suite: ['unit', 'server'], timeout: 60)
  if is_variable('specl2d')
    it_env = server_env
    it_env.set('SPECL2D', specl2d.full_path())
    # The CLI, when it is built, for the bit-identical comparisons.
    foreach cli_var : ['specl2_cli', 'specl2_exe', 'specl2']
      if is_variable(cli_var)
        it_env.set('SPECL2', get_variable(cli_var).full_path())
      endif
    endforeach
    # real answers of the daemon against schema/openapi.yaml (python3-jsonschema)
    test('server_openapi_live', find_program('python3'),
         args: [files('server/test_openapi_live.py'), meson.project_source_root()],
         depends: specl2d, protocol: 'tap', suite: ['integration', 'server'], env: it_env,
         timeout: 300)
    bash = find_program('bash')
    foreach t : ['errors', 'shapes', 'compute', 'jobs', 'auth', 'durability', 'concurrency',
               'nearest', 'surface_api']
      test('server_' + t, bash, args: [files('integration/test_' + t + '.sh')],
           depends: specl2d, protocol: 'tap', suite: ['integration', 'server'],
           env: it_env, timeout: 900)
    endforeach
    # `specl2 remote` (clients/cmd_remote.c) against the live daemon
    test('install', bash, args: [files('integration/test_install.sh'), meson.project_build_root()],
         depends: [specl2d, specl2_cli], protocol: 'tap', suite: ['integration', 'server'],
         env: tests_env, timeout: 120)
    test('remote', bash, args: [files('integration/test_remote.sh')],
         depends: [specl2d, specl2_cli], protocol: 'tap', suite: ['integration', 'cli'],
         env: it_env, timeout: 600)
  endif
endif

# CLI contract tests (exit codes, messages, JSON fields, spectrum files, maps)
test('cli', find_program('cli/test_cli.sh'), args: [specl2_cli], protocol: 'tap',
     suite: ['cli'], env: tests_env, timeout: 300)
test('surface_cli', find_program('cli/test_surface_cli.sh'), args: [specl2_cli], protocol: 'tap',
     suite: ['cli', 'surface'], env: tests_env, timeout: 300)

# clients/classify.sh against a live specl2d (issue 5); needs the daemon built.
if get_option('server') and is_variable('specl2d')
  test('classify', find_program('integration/test_classify.sh'),
       args: [specl2d, specl2_cli, meson.project_source_root() / 'clients' / 'classify.sh'],
       protocol: 'tap', suite: ['integration'], env: tests_env, timeout: 600, is_parallel: false)
endif
test('retrieval_cli', find_program('cli/test_retrieval_cli.sh'), args: [specl2_cli], protocol: 'tap',
     suite: ['cli', 'retrieval'], env: tests_env, timeout: 300)
