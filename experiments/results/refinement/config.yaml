horizon: 1.6
slice_times:
- -0.8
- -1.6
runs:
  uniform_31:
    shape:
    - 31
    - 31
    - 31
    - 31
    stretch:
    - 0
    - 0
    - 0
    - 0
    vel_bounds:
    - 10
    - 10
  uniform_41:
    shape:
    - 41
    - 41
    - 41
    - 41
    stretch:
    - 0
    - 0
    - 0
    - 0
    vel_bounds:
    - 10
    - 10
  uniform_51:
    shape:
    - 51
    - 51
    - 51
    - 51
    stretch:
    - 0
    - 0
    - 0
    - 0
    vel_bounds:
    - 10
    - 10
  stretched_31x31_31x31:
    shape:
    - 31
    - 31
    - 31
    - 31
    stretch:
    - 0
    - 0
    - 4
    - 4
    vel_bounds:
    - 6
    - 8
  stretched_31x31_51x51:
    shape:
    - 31
    - 31
    - 51
    - 51
    stretch:
    - 0
    - 0
    - 4
    - 4
    vel_bounds:
    - 6
    - 8
  stretched_31x31_71x71:
    shape:
    - 31
    - 31
    - 71
    - 71
    stretch:
    - 0
    - 0
    - 4
    - 4
    vel_bounds:
    - 6
    - 8
  stretched_41x41_51x51:
    shape:
    - 41
    - 41
    - 51
    - 51
    stretch:
    - 0
    - 0
    - 4
    - 4
    vel_bounds:
    - 6
    - 8
  stretched_51x51_31x31:
    shape:
    - 51
    - 51
    - 31
    - 31
    stretch:
    - 0
    - 0
    - 4
    - 4
    vel_bounds:
    - 6
    - 8
  stretched_51x51_51x51:
    shape:
    - 51
    - 51
    - 51
    - 51
    stretch:
    - 0
    - 0
    - 4
    - 4
    vel_bounds:
    - 6
    - 8
  stretched_61x61_51x51:
    shape:
    - 61
    - 61
    - 51
    - 51
    stretch:
    - 0
    - 0
    - 4
    - 4
    vel_bounds:
    - 6
    - 8
  stretched_51x51_71x71:
    shape:
    - 51
    - 51
    - 71
    - 71
    stretch:
    - 0
    - 0
    - 4
    - 4
    vel_bounds:
    - 6
    - 8
  bounds10_31x31_61x61:
    shape:
    - 31
    - 31
    - 61
    - 61
    stretch:
    - 0
    - 0
    - 5.2
    - 4.2
    vel_bounds:
    - 10
    - 10
reference: stretched_51x51_71x71
highlight:
- uniform_51
- stretched_51x51_51x51
- stretched_51x51_71x71
lattice: 241
solver:
  scheme: weno5
  integrator: rk3
  dissipation: local
  cfl: 0.75
  dtype: float32
  device: auto
  compile: true
cache_dir: .cache/deepra
results_dir: experiments/results/refinement
base:
  problem:
    name: cartpole
    dynamics:
      name: cartpole
      cart_mass: 1.0
      pole_mass: 0.1
      pole_length: 1.0
      gravity: 9.81
      gear: 10.0
      disturbance:
      - 0.02
      - 0.02
      - 0.05
      - 0.05
    target:
      type: box
      lo:
      - -1.1
      - pi - 0.25
      - -0.1
      - -0.25
      hi:
      - -0.8
      - pi + 0.25
      - 0.1
      - 0.25
    failure:
      type: union
      sets:
      - type: complement
        set:
          type: box
          lo:
          - -1.5
          - null
          - null
          - null
          hi:
          - 1.5
          - null
          - null
          - null
      - type: box
        lo:
        - null
        - pi / 8
        - null
        - null
        hi:
        - null
        - pi / 4
        - null
        - null
      - type: complement
        set:
          type: box
          lo:
          - null
          - null
          - -20
          - -20
          hi:
          - null
          - null
          - 20
          - 20
    horizon: 10.0
    mode: tube
    grid:
      lo:
      - -1.9
      - -pi
      - -10
      - -10
      hi:
      - 1.9
      - pi
      - 10
      - 10
      shape:
      - 51
      - 51
      - 51
      - 51
      periodic_dims:
      - 1
      stretch: null
      centre: null
