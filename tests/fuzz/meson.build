# libFuzzer targets (-Dfuzz=true, clang); see fuzz_read.c.
fuzz_read = executable('fuzz_read', 'fuzz_read.c',
  dependencies: sl2core_dep,
  link_args: ['-fsanitize=fuzzer'],
)
# The seed corpus once through (every valid and invalid test file): a
# quick check that the harness and the parsers agree, not the fuzzing.
test('fuzz_corpus', fuzz_read,
  args: ['-runs=0', meson.project_source_root() / 'tests' / 'data' / 'valid',
         meson.project_source_root() / 'tests' / 'data' / 'invalid'],
  suite: ['fuzz'],
  timeout: 300,
)
