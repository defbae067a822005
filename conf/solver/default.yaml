# How the PDE is discretised: mirrors deepra.grid.solver.SolverSettings. Every app that solves
# a grid (or loads one from the cache) selects this file, so they share one cache.
#   solver.scheme=weno3 solver.compile=false        # override single keys as usual
scheme: weno5          # upwind1 | eno2 | weno3 | weno5
integrator: rk3        # rk1 | rk2 | rk3 (TVD Runge-Kutta)
dissipation: local     # local | global (Lax-Friedrichs)
cfl: 0.75
dtype: float32         # float32 | float64
device: auto           # auto (cuda if available) | cpu | cuda | cuda:0 ...
compile: true          # torch.compile the time step (falls back to eager if unavailable)
