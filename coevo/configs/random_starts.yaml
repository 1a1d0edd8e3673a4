# MyoSuite's random starts, in training and in the sweep's inner loop, with a fitness that measures the body.
# Episodes start from keyframe 2 or 3 with jittered joints (MyoSuite's reset_type "random"); a sweep candidate's
# fitness is the return of the policy's expected excitation over 8 such episodes, from the same seeds in every
# generation.
task:
  random_start: true
sweep:
  eval_policy: expected
  eval_seeds: fixed
