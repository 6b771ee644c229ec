"""The learning side of jaxnav: TAO-TD3, TD3 and SAC, trained and evaluated on `jaxnav.env`.

Modules, from the inside out: `networks` (the flax modules), `tao` (the observation window),
`replay` (episodes stored once, windows gathered at sampling), `agents` (TD3 / TAO-TD3 / SAC
updates and acting), `training` (`make_train`: episodes and updates inside `lax.scan`, pure per
seed), `policies` (policy files and their names), `experiment` (the host loop: programs, CSV
logs, checkpoints, resume, export), `rollouts` (the Monte Carlo episodes, the map-aware
reference's too), `statistics` (metrics and intervals), `evaluation` (one scenario evaluated as
eval.py reports it), `census` (how episodes end), `distributed` (several processes). This side
imports the environment side, never the reverse."""
