# A scene from the procedural generator: like the built-in study-5, with its own seed.
# `usarteam scene show scenarios/generated-288.yaml --seed 4` draws another layout of the kind.
name: generated-288
description: 288 m2, five sub-scenes of 32-80 m2, 60-75 % clutter, 1-4 victims each
seed: 2026
generator:
  area_m2: 288
  n_subscenes: 5
  clutter: [0.60, 0.75]
  victims_per_subscene: [1, 4]
