# A robot whose bottom layer is the Spiral behaviour of spiral.py, named by import path.
# Above it, the built-in proximity_avoid turns away from anything tall ahead.
robot: spiraller
description: Spirals outward across the open arena; turns away from buckets.

sensors:
  range: {kind: rangefinder, count: 2, angles_deg: [30, -30], mount_height_m: 0.30}

motor:
  rate_hz: 20
  moves:
    spin_left:  [-0.6, 0.6]
    spin_right: [0.6, -0.6]

behaviours:
  - name: avoid
    type: proximity_avoid
    priority: 20
    inputs: {range: range}
  - name: spiral
    type: spiral:Spiral       # module spiral (spiral.py, next to this file), class Spiral
    priority: 10
    params: {outer_power: 0.8, growth_per_s: 0.03}

backend: {type: sim, arena: ../../sims/open.yaml}
