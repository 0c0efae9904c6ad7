# A taped course for the line follower (robots/linefollower.yaml): a closed loop of black
# tape, two 1.6 m straights joined by half circles of 0.9 m radius (8.85 m round), on a
# 4.4 m x 3.4 m light floor. A bucket stands on the top straight, so every lap the robot
# must leave the line round it and find the line again; a low rock and a lamp base stand
# beside the course. Coordinates in metres from the south-west corner, x east, y north;
# headings in degrees counter-clockwise from east. Every key is a field of
# subsume.schema.arena.ArenaConfig.
#
#   y=3.4 +--------------------------------------------+
#         |            ( bucket on the tape )           |
#     2.6 |      .-----------( B )-----------.          |
#         |     /                             \         |
#     1.7 |    (     ( bucket )                )        |
#         |     \            rock             /         |
#     0.8 |      '---> start ----------------'          |
#       0 +--------------------------------------------+
#         0    0.5  1.4                     3.0  3.9  4.4
name: course
description: A closed taped loop with a bucket on the line and obstacles beside it.
plugins: []
size_m: [4.4, 3.4]
wall_height_m: 0.15
floor_reflectance: 0.8
tape:
  - closed: true
    width_m: 0.019          # 3/4-inch electrical tape
    reflectance: 0.1
    points_m: [
      [1.4, 0.8], [3, 0.8], [3.233, 0.831], [3.45, 0.921], [3.636, 1.064], [3.779, 1.25],
      [3.869, 1.467], [3.9, 1.7], [3.869, 1.933], [3.779, 2.15], [3.636, 2.336], [3.45, 2.479],
      [3.233, 2.569], [3, 2.6], [1.4, 2.6], [1.167, 2.569], [0.95, 2.479], [0.764, 2.336],
      [0.621, 2.15], [0.531, 1.933], [0.5, 1.7], [0.531, 1.467], [0.621, 1.25], [0.764, 1.064],
      [0.95, 0.921], [1.167, 0.831],
    ]
# The line follower has no light sensors: the one lamp stands in a corner, out of the way.
lamps:
  - {position_m: [4.1, 0.3]}
buckets:
  - {position_m: [2.2, 2.6]}              # on the tape: the detour goes round it
  - {position_m: [2.2, 1.7]}              # inside the loop
rocks:
  - {position_m: [3.0, 1.1], radius_m: 0.08}   # inside the bottom-right bend, off the line
# Each seed moves the obstacles a little (the lamp too), so no two laps are the same.
randomise: {positions_m: 0.04}
start: {x_m: 1.8, y_m: 0.8, heading_deg: 0.0}
mission: {type: course, tape: 0, on_line_m: 0.05, track_m: 0.5}
# The robots a team run places here (none: run a robot file in it with --arena), and how
# the placement finds room for those without a pose (docs/multi-robot.md).
robots: []
placement: {clearance_m: 0.05, attempts: 200, robot_height_m: 0.4}
