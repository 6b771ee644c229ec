"""The command lines, each a `main(argv) -> exit code`: `evaluate` (eval.py, `jaxnav-eval`: Monte
Carlo evaluation into eval.json and eval.csv) and `train` (train.py, `jaxnav-train`). Importing
either gives XLA one host device per CPU core (`distributed.use_every_core`), so import them before
any jax computation; the package itself imports nothing."""
