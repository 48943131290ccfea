# The specl2 CLI: core's public API + jansson for --json.
# (The executable is enabled once every core stage it calls has landed.)
jansson_cli_dep = dependency('jansson', version: '>= 2.11')
cli_sources = files('specl2.c', 'common.c', 'cmd_core.c')
cli_sources += files('cmd_surface.c')
