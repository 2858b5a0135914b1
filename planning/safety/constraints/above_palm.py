"""While delivering, the held fruit stays above the palm unless it is in the funnel.

The fruit point p (the TCP) must satisfy h >= h_req(rho) (height h above the
palm plane, lateral distance rho from the palm centre, see ``palm_funnel``),
a "crater" profile: the funnel floor inside the funnel cone, ``h_min`` on a
rim of width ``rim_width`` around it, then a flank falling with slope
``outer_slope`` so a fruit far from the hand may be low.  The allowed set is
the union of three sets, each with its barrier(s):

    funnel:  b_f = h - floor_height  and  b_w = (r(h) - rho) cos(alpha)
    rim:     b_r = h - h_min
    flank:   b_o = (h - h_min + k (rho - rho_rim)) / sqrt(1 + k^2),
             rho_rim = r(h_min) + rim_width

Each step the branch with the largest barrier value (the funnel's value is
min(b_f, b_w)) is kept, in CBF form b_dot >= -alpha(b) with b_dot = grad b .
J_tcp v.  Keeping one branch of a union keeps the union.  b_r is linear and
b_o convex, so their linearisations are exact or conservative; b_w is concave
(the margin covers it).  Two rows: the branch's barrier(s), the second free
unless the funnel branch is kept.
"""

from dataclasses import dataclass, field

import numpy as np

from planning.safety.barrier import BarrierConfig, barrier_rate_lower_bound, relax_to_reachable
from planning.safety.constraints.base import NV, Constraint, StepContext, StepState
from planning.safety.palm_funnel import ReleaseFunnel
from planning.safety.config import AbovePalmConfig




def above_palm_branches(funnel: ReleaseFunnel, p: np.ndarray, config: AbovePalmConfig) -> list:
    """[(name, [(value, gradient), ...]), ...] for the funnel, rim and flank branches."""
    h, rho, lateral = funnel.height_and_lateral(p)
    n = funnel.normal
    k = config.outer_slope
    rho_rim = funnel.radius_at(config.h_min) + config.rim_width
    flank_value = (h - config.h_min + k * (rho - rho_rim)) / np.hypot(1.0, k)
    flank_grad = (n + k * lateral) / np.hypot(1.0, k)
    return [
        ("funnel", [funnel.floor_barrier(p), funnel.wall_barrier(p)]),
        ("rim", [(h - config.h_min, n.copy())]),
        ("flank", [(flank_value, flank_grad)]),
    ]


def above_palm_value(funnel: ReleaseFunnel, p: np.ndarray, config: AbovePalmConfig) -> float:
    """The barrier of the union (>= 0 allowed): max over branches of their min."""
    return max(min(v for v, _ in parts) for _, parts in above_palm_branches(funnel, p, config))


class AbovePalm(Constraint):
    name = "above_palm"

    def __init__(self, config: AbovePalmConfig | None = None):
        super().__init__(2)
        self.config = config or AbovePalmConfig()
        self.branch = ""

    def fill(self, state: StepState, context: StepContext, A, lo, hi):
        self.relaxed = np.zeros(self.num_rows, dtype=bool)
        self.branch = ""
        if not (context.delivering and context.funnel is not None):
            return
        cfg = self.config
        tcp, jac = state.spheres.tcp_position, state.spheres.tcp_jacobian
        branches = above_palm_branches(context.funnel, tcp, cfg)
        self.branch, parts = max(branches, key=lambda b: min(v for v, _ in b[1]))
        k = len(parts)
        values = np.array([v for v, _ in parts])
        grads = np.array([g for _, g in parts]) @ jac
        A[:k, :NV] = grads
        bound = barrier_rate_lower_bound(values - cfg.barrier.margin, cfg.barrier, state.dt, context.recover)
        lo[:k], self.relaxed[:k] = relax_to_reachable(bound, grads, state.v_prev, state.limits.a_max, state.dt,
                                                      context.relax_fraction)
