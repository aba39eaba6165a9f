"""fiberflow from Python: orientation, IISO vs tensorial viscosity, lubricated squeeze, one FE run.

Run: .venv/bin/python examples/api_example.py   (the FE part needs ngsolve; about a minute)
"""

import numpy as np

from fiberflow.analytic.lubricated import squeeze
from fiberflow.closures import closure
from fiberflow.tensors import rotate2, rotation_matrix
from fiberflow.viscosity import IISO, Tensorial

# The paper's initial orientation: diag(0.81, 0.19, 0) in material axes, rotated by 45 degrees.
A0 = rotate2(np.diag([0.81, 0.19, 0.0]), rotation_matrix(np.pi / 4))
AA = closure(A0, "IBOF")

# Same dissipation, different stress: IISO is coaxial with D (no shear stress under pure
# extension), the tensorial model is not (shear stress tau12 couples to the extension).
D = np.diag([0.5, 0.5, -1.0])  # equibiaxial extension (lubricated squeeze), 1/s
for model in (Tensorial(eta=1e5, beta=99.0), IISO(eta=1e5, beta=99.0)):
    tau = model.stress(D, AA)
    print(
        f"{type(model).__name__:9s} tau12 = {tau[0, 1]:11.5g} Pa,"
        f" dissipation = {model.dissipation(D, AA):.6g} W/m^3"
    )

# Closed-form lubricated squeeze to 50 % with fiber reorientation (paper Sec. 4.1).
for name in ("tensorial", "iiso"):
    r = squeeze(A0, name, beta=99.0, compression=0.5)
    a, b = r.semi_axes[-1]
    print(f"{name:9s} final semi-axes {a:.2f} x {b:.2f} mm, force {r.force[-1]:.4g} N")

# The same case with finite elements, coarse and short (paper Sec. 4.2).
try:
    from fiberflow.fem.squeeze import simulate
except ImportError:
    print("finite elements not installed (pip install -e '.[fem]')")
else:
    fe = simulate(
        A0,
        "tensorial",
        beta=99.0,
        bc="slip",
        compression=0.2,
        maxh=10.0,
        n_steps=10,
        out="results/api_example",
        progress=False,
    )
    print("FE tensorial, 20 %: semi-axes", np.round(fe.semi_axes[-1], 2), "mm")
