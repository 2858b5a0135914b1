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
