# The road suite (docs/suite.md; issue 20 item 3). Each set is the directory of the same name:
# ordinary scenario files with a `suite:` block ({family, vehicles, case: {kind, speed, size}}).
# Parameters may be chosen on the tune set only; the check set reports how the choice falls.
# Written by bench/make_suite.py from the lists of docs/suite.md.
sets:
  tune:
    seeds: [101, 102, 103, 104, 105, 106]     # road and sensor noise
  check:
    seeds: [201, 202, 203, 204, 205, 206]
