# specl2d: the HTTP/JSON shape database (libmicrohttpd, jansson, SQLite).
mhd_dep = dependency('libmicrohttpd', version: '>= 0.9.71')
jansson_dep = dependency('jansson', version: '>= 2.11')
sqlite_dep = dependency('sqlite3', version: '>= 3.35') # RETURNING
crypto_dep = dependency('libcrypto')
python3 = find_program('python3')

schema_sql = files(
  '../schema/sql/001_init.sql',
  '../schema/sql/002_jobs.sql',
  '../schema/sql/003_job_rate.sql',
  '../schema/sql/004_job_recent_rate.sql',
  '../schema/sql/005_folds.sql',
  '../schema/sql/006_shape_warnings.sql',
)
schema_c = custom_target('schema_sql.c',
  input: ['embed_sql.py'] + schema_sql,
  output: 'schema_sql.c',
  command: [python3, '@INPUT0@', '@OUTPUT@', schema_sql],
)

server_inc = include_directories('.')
server_deps = [sl2core_dep, mhd_dep, jansson_dep, sqlite_dep, crypto_dep, thread_dep,
               openblas_dep, m_dep]

# The pieces without HTTP or numerics (unit-tested in tests/server).
specl2d_base = static_library('specl2d_base',
  'config.c', 'log.c', 'errors.c', 'db.c', 'tokens.c', 'codec.c', 'estimate.c', schema_c,
  include_directories: server_inc,
  dependencies: server_deps,
)
specl2d_base_dep = declare_dependency(link_with: specl2d_base, include_directories: server_inc,
                                      dependencies: server_deps)

# The daemon links core's readers, eigen solver, embedding and matching;
# it is built once all of them are in core (flip this then).
specl2d_ready = true
if specl2d_ready
  specl2d = executable('specl2d',
    'main.c', 'pool.c', 'http.c', 'pipeline.c', 'cache.c', 'folds.c', 'metrics.c', 'work.c',
    'routes_misc.c', 'routes_shapes.c', 'routes_compute.c', 'routes_jobs.c',
    'routes_retrieval.c', 'routes_surface.c',
    dependencies: specl2d_base_dep,
    install: true,
  )
endif
install_data('../etc/specl2d.conf', install_dir: get_option('sysconfdir'))
prefix = get_option('prefix')
unit_dir = get_option('systemd_unit_dir')
if unit_dir == ''
  unit_dir = prefix / 'lib' / 'systemd' / 'system'
endif
doc_dir = prefix / get_option('datadir') / 'doc' / 'specl2'
unit_conf = configuration_data()
unit_conf.set('bindir', prefix / get_option('bindir'))
unit_conf.set('sysconfdir', prefix / get_option('sysconfdir'))
unit_conf.set('docdir', doc_dir)
unit_conf.set('unitdir', unit_dir)
specl2d_unit = configure_file(input: '../etc/specl2d.service.in', output: 'specl2d.service',
                              configuration: unit_conf, install: true, install_dir: unit_dir)
install_data('../README.md', install_dir: doc_dir)
