# A small hand-made scene (96 m2): two sub-scenes above a start hall.
# Cells are 0.5 m; rectangles are row0, col0, row1, col1 with exclusive ends; every cell
# outside the hall, the sub-scenes and the doorways is structural wall (2 m high).
name: small-handmade
description: two sub-scenes joined to each other and to the hall, two victims, two distractors
seed: 3            # surface textures only
rows: 16
cols: 24
hall: {row0: 12, col0: 1, row1: 15, col1: 23}
subscenes:
  - {row0: 1, col0: 1, row1: 11, col1: 14}    # 0: 10 x 13 cells = 32.5 m2
  - {row0: 1, col0: 15, row1: 11, col1: 23}   # 1: 10 x 8 cells = 20 m2
doorways:
  - {row0: 11, col0: 5, row1: 12, col1: 7}    # sub-scene 0 <-> hall
  - {row0: 11, col0: 18, row1: 12, col1: 20}  # sub-scene 1 <-> hall
  - {row0: 4, col0: 14, row1: 6, col1: 15}    # sub-scene 0 <-> sub-scene 1
objects:
  - {kind: climbable_pile, row0: 2, col0: 3, row1: 5, col1: 7, height_m: 0.25}
  - {kind: non_climbable_pile, row0: 6, col0: 9, row1: 9, col1: 12, height_m: 1.0}
  - {kind: furniture, row0: 1, col0: 9, row1: 2, col1: 13, height_m: 0.7}
  - {kind: wall, row0: 8, col0: 2, row1: 9, col1: 6, height_m: 1.5}
  - {kind: climbable_pile, row0: 9, col0: 9, row1: 11, col1: 13, height_m: 0.2}
  - {kind: non_climbable_pile, row0: 2, col0: 19, row1: 4, col1: 22, height_m: 0.9}
  - {kind: climbable_pile, row0: 6, col0: 16, row1: 8, col1: 19, height_m: 0.2}
  - {kind: furniture, row0: 8, col0: 21, row1: 10, col1: 23, height_m: 0.6}
victims:
  - {row: 5, col: 8, heading: N, covered_fraction: 0.0}    # head on (5, 8), feet on (6, 8)
  - {row: 5, col: 20, heading: W, covered_fraction: 0.3}   # head on (5, 20), feet on (5, 21)
distractors:
  - {row: 1, col: 2, kind: wood}
  - {row: 9, col: 16, kind: cardboard}
starts:
  - {row: 13, col: 11, heading: N}
  - {row: 13, col: 12, heading: N}
  - {row: 12, col: 11, heading: N}
  - {row: 12, col: 12, heading: N}
  - {row: 14, col: 11, heading: E}
  - {row: 14, col: 12, heading: W}
