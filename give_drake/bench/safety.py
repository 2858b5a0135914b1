"""Benchmarks of the safety filter (``python -m give_drake.bench.safety``).

Each function returns a dict of timings in microseconds (and counts); the
project's ``python -m give_drake.bench`` collects them.

Times are wall-clock (OSQP's own ``solve_time``, ``perf_counter`` per step)
plus the step's thread CPU time, which is less disturbed by other processes
on a shared machine.

* ``bench_filter_step``: a handover-like scene with every constraint switched
  on and binding now and then (hand near the arm's path, delivering to an open
  palm, table and chest near): OSQP solve time and whole-step time per step,
  and how many of the QP's rows were pruned (implied by the joint box).  With
  ``repeats`` > 1 the same (deterministic) run is repeated and each step's
  fastest time is kept as well (``*_min_over_repeats``): on a shared machine
  that removes most of the time lost to other processes.
* ``bench_sphere_scaling``: the same for 8, 32 and 128 collision spheres.
* ``bench_pink_comparison``: the same velocity-IK problem -- track v_ref
  under joint position / velocity / acceleration limits and the human
  clearance barriers -- solved with pink (``pin-pink``, optional) and with
  this filter, side by side.
"""

import time

import numpy as np

from planning.robot_model import ArmModel
from planning.safety import FilterInputs, HumanPoints, PalmState, SafetyFilter, SafetyFilterConfig
from planning.safety.spheres import ARM_SPHERES, resampled_spheres

DT = 0.01


def _stats(samples_s) -> dict:
    us = np.asarray(samples_s) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(np.mean(us)), "max_us": float(np.max(us))}


def _hand(centre):
    """Palm centre, finger points and forearm points (as the human model gives)."""
    offsets = [[0.0, 0.0, 0.0]]
    for angle in np.linspace(-0.9, 0.9, 5):
        for reach in (0.03, 0.06, 0.09):
            offsets.append([-reach * np.cos(angle), reach * np.sin(angle), 0.0])
    offsets += [[0.08 * i, 0.0, 0.0] for i in range(1, 6)]
    radii = [0.03] + [0.01] * 15 + [0.035] * 5
    return np.asarray(centre) + np.array(offsets), np.array(radii)


def _scene(arm: ArmModel):
    """Reference trajectory around a point near the palm, and the human."""
    centre = arm.tcp_pose(arm.q_home).translation + np.array([0.12, -0.12, -0.12])
    points, radii = _hand(centre)
    palm = PalmState(centre, np.array([0.0, 0.0, 1.0]), True, True)
    return points, radii, palm


def _reference(arm: ArmModel, k: int) -> np.ndarray:
    w = 2 * np.pi * 0.4
    amp = np.array([0.5, 0.3, 0.4, 0.5, 0.6, 0.8])
    q = arm.q_home + amp * np.sin(w * k * DT)
    v = amp * w * np.cos(w * k * DT)
    return np.concatenate([q, v, -amp * w * w * np.sin(w * k * DT)])


def _run(filt: SafetyFilter, arm: ArmModel, steps: int) -> dict:
    points, radii, palm = _scene(arm)
    filt.reset(arm.q_home, gripper=0.0)
    solve, step, cpu, iters, active, stops, pruned = [], [], [], [], {}, 0, []
    for k in range(steps):
        mem = filt.memory
        human = HumanPoints(points + np.array([0.0, 0.05 * np.sin(k * DT), 0.0]), radii, True, k * DT)
        inputs = FilterInputs(_reference(arm, k), np.concatenate([mem.q, mem.v]), 0.0, 0.06,
                              human, palm, 1.0 if (k // 200) % 2 else 0.0)
        cpu_start = time.thread_time()
        out = filt.step(inputs)
        cpu_time = time.thread_time() - cpu_start
        d = out.diagnostics
        if d.safe_stop_reason:
            stops += 1
            continue
        solve.append(d.solve_time)
        step.append(d.step_time)
        pruned.append(int(filt.pruned.sum()))
        cpu.append(cpu_time)
        iters.append(d.iterations)
        for name in d.active:
            active[name] = active.get(name, 0) + 1
    return {"steps": steps, "qp_rows": filt.num_rows, "spheres": len(filt.spheres),
            "osqp_solve": _stats(solve), "filter_step": _stats(step), "filter_step_cpu": _stats(cpu),
            "osqp_iterations_median": float(np.median(iters)), "osqp_iterations_p99": float(np.percentile(iters, 99)),
            "rows_pruned_median": float(np.median(pruned)), "safe_stops": stops, "steps_with_active": active,
            "_samples": (np.asarray(solve), np.asarray(step))}


def bench_filter_step(steps: int = 2000, repeats: int = 1) -> dict:
    """Solve and step time with all constraints on (issue 13 goals: OSQP solve
    median <= 50 us, p99 <= 200 us; whole step median <= 250 us, p99 <= 800 us)."""
    arm = ArmModel()
    runs = [_run(SafetyFilter(arm, SafetyFilterConfig()), arm, steps) for _ in range(repeats)]
    result = runs[0]
    samples = [r.pop("_samples") for r in runs]
    if repeats > 1 and all(len(s[0]) == len(samples[0][0]) for s in samples):
        result["osqp_solve_min_over_repeats"] = _stats(np.min([s[0] for s in samples], axis=0))
        result["filter_step_min_over_repeats"] = _stats(np.min([s[1] for s in samples], axis=0))
    result["repeats"] = repeats
    return result


def bench_sphere_scaling(counts=(16, 32, 128), steps: int = 600) -> dict:
    arm = ArmModel()
    out = {}
    for n in counts:
        specs = resampled_spheres(n) if n != len(ARM_SPHERES) else ARM_SPHERES
        res = _run(SafetyFilter(arm, SafetyFilterConfig(), specs), arm, steps)
        res.pop("_samples")
        out[str(n)] = {"qp_rows": res["qp_rows"], "osqp_solve": res["osqp_solve"],
                       "filter_step": res["filter_step"], "osqp_iterations_median": res["osqp_iterations_median"]}
    return out


def bench_pink_comparison(steps: int = 600, acceleration_limit: bool = False) -> dict:
    """pink's velocity IK vs this filter on the same tracking problem.

    Both track v_ref (pink: a PostureTask towards q + v_ref dt, i.e. the cost
    ||v - v_ref||^2 up to scale; here: W = I) under joint position and
    velocity limits (pink: ConfigurationLimit, VelocityLimit) and one barrier
    per (robot sphere, nearest human point) -- pink's ``Barrier`` subclassed
    with the same distance and Jacobian; the filter's other constraints are
    switched off.  pink solves with OSQP through qpsolvers.  Timings are whole
    steps (kinematics + assembly + solve) through each library's Python API;
    same machine, same trajectory.  With ``acceleration_limit`` both also
    limit acceleration (pink: AccelerationLimit, whose continuous braking
    bound lets a joint overshoot its limit in discrete time, after which pink
    reports no solution: those steps count as ``pink_failures``).
    """
    try:
        import pink
        import pinocchio as pin
        import qpsolvers
        from pink.barriers import Barrier
        from pink.limits import AccelerationLimit, ConfigurationLimit, VelocityLimit
        from pink.tasks import PostureTask
    except ImportError as error:
        return {"available": False, "reason": f"pink not installed ({error})"}
    if "osqp" not in qpsolvers.available_solvers:
        return {"available": False, "reason": "qpsolvers has no osqp"}

    arm = ArmModel()
    config = SafetyFilterConfig()
    for name in ("above_palm", "table_clearance", "self_clearance", "speed_separation"):
        getattr(config, name).enabled = False
    config.joint_acceleration.enabled = acceleration_limit
    filt = SafetyFilter(arm, config)
    points, radii, _ = _scene(arm)
    hc = config.human_clearance
    spheres = filt.spheres

    class HumanSphereBarrier(Barrier):
        """h_i = d_i - d_min for each robot sphere's nearest human point."""

        def __init__(self):
            super().__init__(dim=len(spheres), gain=hc.barrier.gamma, safe_displacement_gain=0.0)

        def compute_barrier(self, configuration):
            return self._distances(configuration.q)[0] - hc.d_min - hc.barrier.margin

        def compute_jacobian(self, configuration):
            return self._distances(configuration.q)[1]

        def _distances(self, q):
            s = spheres.evaluate(q)
            diff = s.centres[:, None, :] - points[None]
            dist = np.linalg.norm(diff, axis=2)
            j = np.argmin(dist - radii[None], axis=1)
            n = diff[np.arange(len(j)), j] / dist[np.arange(len(j)), j, None]
            d = dist[np.arange(len(j)), j] - s.radii - radii[j]
            return d, np.einsum("mi,mij->mj", n, s.jacobians)

    model = pin.Model(arm.model)
    model.lowerPositionLimit, model.upperPositionLimit = arm.limits.q_min.copy(), arm.limits.q_max.copy()
    model.velocityLimit = arm.limits.v_max.copy()
    limits = [ConfigurationLimit(model, config_limit_gain=0.5), VelocityLimit(model)]
    if acceleration_limit:
        limits.append(AccelerationLimit(model, arm.limits.a_max.copy()))
    posture = PostureTask(cost=1.0)
    barrier = HumanSphereBarrier()
    configuration = pink.Configuration(model, model.createData(), arm.q_home.copy())
    from pink.exceptions import NoSolutionFound

    def reference(k):        # kept inside the limits: pink has no safe-stop of its own
        ref = _reference(arm, k)
        ref[:6] = np.clip(ref[:6], arm.limits.q_min + 0.05, arm.limits.q_max - 0.05)
        return ref

    pink_times, pink_q, pink_failures = [], arm.q_home.copy(), 0
    for k in range(steps):
        v_ref = filt.reference_velocity(pink_q, reference(k))
        start = time.perf_counter()
        posture.set_target(pink_q + v_ref * DT)
        try:
            v = pink.solve_ik(configuration, [posture], DT, solver="osqp", limits=limits,
                              barriers=[barrier], safety_break=False)
        except NoSolutionFound:
            v, pink_failures = np.zeros(6), pink_failures + 1
        pink_times.append(time.perf_counter() - start)
        # A fresh array each step: pink's barrier cache compares against the
        # array it last saw, which integrate_inplace would modify in place.
        pink_q = pin.integrate(model, configuration.q, v * DT)
        configuration.update(pink_q.copy())
        for lim in limits:
            if isinstance(lim, AccelerationLimit):
                lim.set_last_integration(v, DT)

    filt.reset(arm.q_home)
    ours = []
    for k in range(steps):
        mem = filt.memory
        out = filt.step(FilterInputs(reference(k), np.concatenate([mem.q, mem.v]), 0.0, 0.0,
                                     HumanPoints(points, radii, True, k * DT)))
        ours.append(out.diagnostics.step_time)
    pink_stats, our_stats = _stats(pink_times), _stats(ours)
    return {"available": True, "pink_version": pink.__version__, "steps": steps,
            "acceleration_limit": acceleration_limit,
            "pink_step": pink_stats, "pink_failures": pink_failures, "filter_step": our_stats,
            "median_ratio_pink_over_filter": pink_stats["median_us"] / our_stats["median_us"]}
