# specl2: spectral l2-distance shape retrieval (Lai, Shi et al.).
project('specl2', 'c',
  version: '0.1.0',
  license: 'MIT',
  meson_version: '>= 1.0.1',
  default_options: [
    'c_std=c11',
    'warning_level=3',
    'buildtype=debugoptimized',
    'b_ndebug=if-release',
  ])

cc = meson.get_compiler('c')

# ---------------------------------------------------------------- warnings
add_project_arguments(cc.get_supported_arguments([
  '-Wshadow', '-Wstrict-prototypes', '-Wmissing-prototypes', '-Wformat=2',
  '-Wno-unused-parameter', '-Wvla', '-Wpointer-arith', '-Wnull-dereference',
  '-D_DEFAULT_SOURCE',
]), language: 'c')

# ------------------------------------------------------------ dependencies
m_dep = cc.find_library('m')
thread_dep = dependency('threads')
zlib_dep = dependency('zlib')
arpack_dep = dependency('arpack')
openblas_dep = dependency('openblas')
lapacke_dep = dependency('lapacke')

# SuiteSparse 7+ ships CHOLMOD.pc; Debian 12 (SuiteSparse 5.12, CHOLMOD 3.0) does not.
cholmod_dep = dependency('CHOLMOD', required: false)
if not cholmod_dep.found()
  cholmod_lib = cc.find_library('cholmod', required: true)
  cholmod_inc = include_directories('/usr/include/suitesparse')
  if not cc.has_header('cholmod.h', include_directories: cholmod_inc)
    error('cholmod.h not found in /usr/include/suitesparse: install libsuitesparse-dev')
  endif
  cholmod_dep = declare_dependency(dependencies: cholmod_lib, include_directories: cholmod_inc)
endif

# libgiftiio has no .pc file on Debian.
gifti_lib = cc.find_library('giftiio', required: true)
gifti_inc = include_directories('/usr/include/gifti', '/usr/include/nifti')
gifti_dep = declare_dependency(dependencies: gifti_lib, include_directories: gifti_inc)

# The shared mesh collection: the data_dir option, else ../shared/data beside
# the source tree, else (a clone of a local checkout, as CI makes in a
# temporary folder) ../shared/data beside the checkout it was cloned from.
data_dir = get_option('data_dir')
if data_dir == ''
  data_dir = meson.project_source_root() / '..' / 'shared' / 'data'
  if not import('fs').is_dir(data_dir)
    origin = run_command('git', '-C', meson.project_source_root(), 'remote', 'get-url', 'origin',
                         check: false)
    beside_origin = origin.stdout().strip() / '..' / 'shared' / 'data'
    if origin.returncode() == 0 and origin.stdout().strip().startswith('/') and import('fs').is_dir(beside_origin)
      data_dir = beside_origin
    endif
  endif
endif

# Fuzzing (tests/fuzz/fuzz_read.c says how to run it): coverage for every
# target, the fuzzer's main only for the fuzz targets.
if get_option('fuzz')
  if cc.get_id() != 'clang'
    error('-Dfuzz=true needs clang (CC=clang meson setup ...): libFuzzer is part of clang')
  endif
  # clang does not honour bvh.c's GCC pragma for the 4-wide vectors' ABI note
  add_project_arguments('-fsanitize=fuzzer-no-link', cc.get_supported_arguments('-Wno-psabi'),
                        language: 'c')
endif

# ThreadSanitizer instruments the ifunc resolvers of bvh.c's target_clones,
# which the loader runs before TSan's runtime is up: every binary crashed
# before main. Such a build compiles the hot queries once (baseline).
if get_option('b_sanitize').contains('thread')
  add_project_arguments('-DSL2_NO_CLONES', language: 'c')
endif

subdir('core')
subdir('clients')
if get_option('server')
  subdir('server')
endif
if get_option('tests')
  subdir('tests')
  subdir('bench')
endif
if get_option('fuzz')
  subdir('tests/fuzz')
endif

summary({
  'CHOLMOD': cholmod_dep.found(),
  'ARPACK': arpack_dep.version(),
  'OpenBLAS': openblas_dep.version(),
  'GIfTI (libgiftiio)': gifti_lib.found(),
}, section: 'Numerics')
summary({
  'server (specl2d)': get_option('server'),
  'tests': get_option('tests'),
  'fuzz targets': get_option('fuzz'),
  'shared data': data_dir,
}, section: 'Configuration')
