# A robot with a sensor kind that subsume does not ship: the IR beacon finder of the
# subsume-beacon package (pip install -e examples/04_sensor_plugin). It homes on the lit
# lamp's beacon, turns away from buckets, gets itself unstuck and wanders when the beacon is
# out of view.
robot: beacon_homer
description: Homes on the lit lamp's infrared beacon; avoids buckets; wanders otherwise.

sensors:
  # The beacon finder sits on the front edge, looking straight ahead over 120 degrees.
  beacon: {kind: beacon, field_deg: 120, range_m: 3.0, noise_deg: 1.5, rate_hz: 20, mount: {x_m: 0.11}}
  range: {kind: rangefinder, count: 2, angles_deg: [30, -30], mount_height_m: 0.30}
  encoder: {kind: wheel_encoder}

motor:
  rate_hz: 20
  moves:
    forward:    [0.8, 0.8]
    arc_left:   [0.35, 0.8]
    arc_right:  [0.8, 0.35]
    spin_left:  [-0.6, 0.6]
    spin_right: [0.6, -0.6]
    back_arc_left: [0.0, -0.8]

behaviours:
  - name: avoid
    type: proximity_avoid
    priority: 30
    inputs: {range: range}
    params: {threshold_m: 0.40, clear_m: 0.50, turn_past_s: 0.3}
  - name: unstick
    type: slip_recovery
    priority: 25
    inputs: {encoder: encoder, drive: motor, range: range}
  - name: home
    type: home_on_beacon      # the entry point of subsume-beacon
    priority: 20
    inputs: {beacon: beacon}
  - name: wander
    type: random_walk
    priority: 10

backend: {type: sim, arena: ../../sims/arena.yaml}
