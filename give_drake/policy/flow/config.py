"""Configuration of the ``flow`` policy backend (dataclasses only): which weights,
how to run them.  The network's own sizes travel inside the checkpoint
(``configuration_flow.FlowPolicyConfig``)."""

import dataclasses as dc


@dc.dataclass
class FlowBackendConfig:
    checkpoint: str = ""        # weights; "" = models/flow_give.pt; relative: from the repo root
    threads: int = 1            # torch threads for inference (process-wide; 0 = leave torch's)
    euler_steps: int = 0        # integration steps per chunk; 0 = the checkpoint's
    # Sampling temperature: a_0 = noise_scale * eps.  1 samples the learned distribution
    # (eq. 3); 0.5 keeps consecutive chunks from jittering (BENCHMARKS.md "Flow policy").
    noise_scale: float = 0.5
    # Seconds of each chunk executed before the next is sampled (the PolicySystem's
    # period for this backend); 0 = the whole chunk, (H - 1) x step (1.5 s for the
    # shipped nets).  A single-frame policy cannot see how long the demonstrator
    # still waited before moving, so a short period re-asks it inside the wait and
    # the robot never starts (BENCHMARKS.md "Flow policy", session 12).
    replan_period: float = 0.0
