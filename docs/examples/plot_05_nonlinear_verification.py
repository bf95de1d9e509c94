"""
Verification on the nonlinear vehicle
=====================================

A design made on an IPDT model is a design for a linear approximation of a linear
approximation. :func:`~auvdepth.studies.verify.run_verification` carries it back: the exact-delay
margins on the full linear model with the actuator, then the same sampled controller and
servo on the linear and on the nonlinear vehicle (full kinematics, the
:math:`\\sin\\theta` restoring moment, the travel limit on the servo's state), for a small and a
large depth change. The verdict is about the nonlinear vehicle: the loop is stable (the
margins on the full linear model, the nonlinear model's Jacobian at trim) and every step
settles to 2 % with no sustained limit cycle at the travel limit. Beside it, the largest
departure of the nonlinear depth from the linear one is reported against 2 % of the step (the
settling band): within it the linear model predicts the manoeuvre. ``require_agreement=True``
makes that a criterion too.
"""

import math

from auvdepth.report.verify import figure_verification
from auvdepth.studies.verify import run_verification, verify_paper_designs

# %%
# A design that meets its margins on the DSRV
# -------------------------------------------
# The ``dsrv`` preset: the physically consistent ``nondimensional`` convention and
# ``DSRV.py``'s 1 s stern-plane lag, which the IPDT fit includes.

result = run_verification(
    "dsrv",
    "gain-margin",
    gain_margin=2.0,
    phase_margin=math.radians(60.0),
    steps=(1.0, 20.0),
)
for line in result.summary():
    print(line)

# %%
# The 1 m step stays linear. The 20 m step drives the stern plane to its limit and pitches
# the vehicle by about 30 deg, where :math:`\sin\theta` and the full kinematics
# :math:`\dot z = -u_0\sin\theta + w\cos\theta` part from their linearisations: the
# nonlinear depth leaves the 2 % band around the linear one, so the linear model does not
# predict that manoeuvre. The vehicle itself still settles without a limit cycle, so the
# design is verified, with the departure reported; required, it fails the design.

strict = run_verification(
    "dsrv",
    "gain-margin",
    gain_margin=2.0,
    phase_margin=math.radians(60.0),
    steps=(20.0,),
    require_agreement=True,
)
print(strict.summary()[-1])

fig_small = figure_verification(result.steps[0])
fig_large = figure_verification(result.steps[1])

# %%
# The stern-plane limit matters far more than the nonlinearity: against a linear run without
# the travel limit the nonlinear depth differs by much more than against the limited one.

for step in result.steps:
    print(
        f"{step.step:4.0f} m: nonlinear vs linear {100 * step.depth_deviation:.2f} % of the "
        f"step, vs linear without limits {100 * step.unlimited_deviation:.2f} %"
    )

# %%
# The paper's Table II on the nonlinear vehicles
# ----------------------------------------------
# Kadam & Tiwari simulate their designs on the IPDT model only. Here they run on the paper's
# vehicle (its printed equations) and on the DSRV with the consistent convention and the lag.
# On the paper's own equations the nonlinear vehicle follows the linear model closely; on the
# DSRV the Am = 1 design does not settle and ends in a limit cycle at the travel limit, and
# the 20 m steps of Am = 2 and 3 settle but leave the 2 % band around the linear model.

paper = verify_paper_designs()


def seconds(x):
    return "not settled" if x is None else f"{x:.1f} s"


for row in paper.rows():
    print(
        f"{row['vehicle']:12s} Am = {row['gain_margin_requested']:g}, {row['step']:4.0f} m: "
        f"settling {seconds(row['settling_time_nonlinear'])}, "
        f"overshoot {row['overshoot_percent_nonlinear']:.1f} %, "
        f"deviation {100 * row['depth_deviation']:.2f} %, agrees: {row['agrees']}, "
        f"passes: {row['passes']}"
    )
