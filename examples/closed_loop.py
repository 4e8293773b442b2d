"""One closed loop of Problem 1: a square of four unicycles estimates the Table 7.1 plume.

model -> formation -> planner -> mission -> log. Run: python examples/closed_loop.py
"""

import numpy as np

from optsample.mission import FitPolicy, mission
from optsample.models import plume_model
from optsample.planning import GreedyDOptimal
from optsample.robots import CommunicationGraph, Formation, FormationController
from optsample.world.analytic import ImpulsePlumeField
from optsample.world.region import Region

truth = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])  # Dxx Dyy Dxy C0 x0 y0 t0 (Table 7.1)
field = ImpulsePlumeField(*truth)                      # what the robots sample
model = plume_model("advection-diffusion-2d")          # what the leader fits, (3.7)
formation = Formation.square(6.0)                      # 4 agents on a 6 m square
controller = FormationController(formation, CommunicationGraph.ring(4),
                                 gamma=1.0, alpha=1.0, k=0.5, d=0.5, v_max=2.0, omega_max=3.0)
planner = GreedyDOptimal(model, formation, noise_std=0.1, epsilon=1.0, v_sat=1.0, Ts=1.0)

log = mission(field=field, model=model, planner=planner, controller=controller,
              start=[70.0, 70.0], theta0=truth * 1.1, noise_std=0.1, Ts=1.0, n_steps=150,
              rng=np.random.default_rng(0), fit=FitPolicy(every=10),
              region=Region.rectangle(160.0, 160.0), t_start=100.0, substeps=5)

print(f"{len(log.y)} samples, {len(log.fits)} fits, final log det FIM {log.logdet_fim[-1]:.1f}")
for name, est, true in zip(log.param_names, log.theta_hat[-1], truth):
    print(f"{name}: estimate {est:.6g}, truth {true:.6g}")
