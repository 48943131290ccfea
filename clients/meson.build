# The specl2 CLI: core's public API + jansson for --json.
jansson_cli_dep = dependency('jansson', version: '>= 2.11')
cli_sources = files('specl2.c', 'common.c', 'cmd_core.c')
cli_sources += files('cmd_surface.c')
cli_sources += files('cmd_retrieval.c')
# `specl2 remote`: the specl2d client; libcurl is a dependency of the CLI only
curl_cli_dep = dependency('libcurl', version: '>= 7.62')
cli_sources += files('cmd_remote.c')

specl2_cli = executable('specl2', cli_sources,
  dependencies: [sl2core_dep, jansson_cli_dep, curl_cli_dep, m_dep, openblas_dep],
  install: true)
