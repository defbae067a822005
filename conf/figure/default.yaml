# The x-theta slice of the zero level sets (the paper's Fig. 2). A problem file
# (conf/problem/*.yaml, `# @package _global_`) may set its own `figure:` keys: it comes after
# this group in every defaults list, and command-line overrides (figure.dims=[x,v]) win over both.
dims: [x, theta]       # the two state dims on the axes (names or indices)
fixed:                 # values of the other dims on the slice (names or indices)
  xdot: 0.0
  thetadot: 0.0
slice_times: [-0.8, -1.6, -2.4, -3.2]   # one panel per time, as in the paper's Fig. 2
resolution: 201        # evaluation points per plotted axis
bounds: null           # [[lo, hi], [lo, hi]] of the plotted dims; null = the grid's extent
                       # (e.g. [[-1.9, 1.9], [0, 2 * pi]] to centre the hanging-down target)
