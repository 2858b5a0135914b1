"""Helpers shared by the safety-filter test modules."""


def isolated_filter(arm, keep=()):
    """A SafetyFilter with every geometric constraint off except ``keep``:
    for tests of one constraint class at a time."""
    from planning.safety import SafetyFilter, SafetyFilterConfig
    cfg = SafetyFilterConfig()
    for name in ("table_clearance", "self_clearance", "own_arm_clearance", "human_clearance",
                 "above_palm", "speed_separation", "pinch_guard", "arm_body_clearance"):
        if name not in keep:
            getattr(cfg, name).enabled = False
    return SafetyFilter(arm, cfg)
