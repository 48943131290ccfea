# libspecl2: numerical geometry only. No HTTP, JSON or SQLite here: the
# dependency list below is what keeps it that way.
core_inc = include_directories('include')

core_sources = files(
  'src/util.c',
  'src/eigen_obj.c',
  'src/mesh.c',
  'src/store.c',
  'src/operator.c',
  'src/read.c',
  'src/read_off.c',
  'src/read_obj.c',
  'src/read_ply.c',
  'src/read_stl.c',
  'src/read_gifti.c',
  'src/read_freesurfer.c',
  'src/read_vtk.c',
  'src/embed.c',
  'src/bvh.c',
  'src/match.c',
  'src/fold.c',
  'src/eigen.c',
)

# surface analysis (issue 6): sl2/surface.h
core_sources += files(
  'src/fem.c',
  'src/geodesic.c',
  'src/curvature.c',
  'src/export.c',
  'src/evaluate.c',
  'src/segment.c',
  'src/sulci.c',
  'src/refine.c',
)

# classification and retrieval (issue 5): sl2/retrieval.h
core_sources += files('src/retrieval.c')

core_deps = [m_dep, thread_dep, zlib_dep, arpack_dep, openblas_dep, lapacke_dep,
             cholmod_dep, gifti_dep, dependency('expat')]

libspecl2 = static_library('specl2', core_sources,
  include_directories: core_inc,
  dependencies: core_deps,
  install: true,
)

# the public headers (sl2/alloc_test.h, the tests' allocation-failure hook,
# stays in the source tree) and a pkg-config file with what a static link
# needs: `cc prog.c $(pkg-config --cflags --libs --static specl2)`
install_headers(
  'include/sl2/sl2.h', 'include/sl2/error.h', 'include/sl2/mesh.h', 'include/sl2/operator.h',
  'include/sl2/eigen.h', 'include/sl2/store.h', 'include/sl2/embed.h', 'include/sl2/match.h',
  'include/sl2/surface.h', 'include/sl2/retrieval.h',
  subdir: 'sl2')
import('pkgconfig').generate(libspecl2,
  name: 'specl2',
  description: 'spectral l2-distance between triangle meshes (Lai, Shi et al.)',
  version: meson.project_version(),
)

sl2core_dep = declare_dependency(
  link_with: libspecl2,
  include_directories: core_inc,
  dependencies: [m_dep, thread_dep],
)
