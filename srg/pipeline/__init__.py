"""`srg pipeline`: the reproduction as a graph of stages, run on a pool sized to the machine.

    srg pipeline table1 --preset cpu --sims mujoco,pybullet [--tasks ...] [--variants ...]
    srg pipeline demos | perception | strips ...
    srg pipeline table1 --dry-run          # what would run, what is done, and about how long

Stages (per simulator and task): demos -> perception models (depth student, grasp detector) ->
their evaluation across the exposures; demos -> train(variant, training seed) -> its sweep on the
test seeds, a sweep also waiting for the perception models its variant reads (one training
and sweep per seed of the preset's `[policy] train_seeds`, or of `train_seeds_of` for the models it names); every sweep of a simulator -> its
report.
Each stage is one `srg` command in its own process, with its output in a log of its own
(`Layout.pipeline_logs()`), and knows whether its outputs are complete (`done`) from the same
evidence the commands use: the demos' manifest, the checkpoint's step, the episodes' cells and
their model hash. Only stages whose outputs are incomplete run, with what they need: a sweep
complete in a committed episodes.csv is skipped without recording demos or training anything
for it. A stage that fails stops the stages that depend on it and nothing else.

Scheduling: a stage asks for a range of cores (a training one thread to all of them, a sweep
one worker to the preset's workers). Ready stages start in priority order (sweeps first, so a
trained model is measured before anything else; then demos and perception, so that every
model's cross-simulator sweep can follow its training at once; trainings in the paper's order,
perception evaluation) and each gets as many cores as the ready stages after it leave
free, so two trainings run side by side on one thread each (`srg bench train`: more steps per
second than one training on both cores) and a lone training gets every core. A sweep starts
as soon as its model is trained, beside the trainings still running. Every command resumes
what it finds (`srg train --resume`, a perception training's resume state, the sweep's
written cells, the recorded demos), so a killed pipeline, run again, continues where it stopped.
"""
