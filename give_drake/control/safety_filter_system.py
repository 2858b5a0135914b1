"""SafetyFilterSystem: the Pinocchio/OSQP safety filter as a Drake LeafSystem.

Sits between the chunk smoother and the plant's PD actuation.  Every
``config.dt`` (periodic unrestricted update) it runs one step of
``planning.safety.SafetyFilter`` and keeps the filter's own integrated command
state (``FilterMemory``) in its abstract state; it re-syncs to the measured
state only when that is far away (``resync_tolerance``).  An initialisation
event starts the command state at the measured ``arm_state`` / ``gripper_state``.
Outputs depend on the state only (no direct feedthrough).  A third abstract
state, ``SafetyRecord``, counts the steps each fallback QP answered and each
safe-stop reason with the time it first happened (``record(context)``, for the
episode record: a flagged safe stop then says why).

Input ports
  arm_command      (18)  q, v, a desired from the smoother (unconnected: hold)
  arm_state        (12)  measured q, v
  gripper_command  (1)   desired opening width, m (unconnected: keep the last)
  gripper_state    (1)   measured opening width, m
  human_points     (abstract ``HumanPoints``; unconnected: no human)
  palm             (abstract ``PalmState``; unconnected: no palm)
  delivering       (1)   1.0 while carrying the object to the palm (unconnected: 0)
Output ports
  arm_desired_state (12) q, v for the plant's PD
  gripper_desired   (1)  width, m, after the gripper interlock
  diagnostics       (abstract ``SafetyDiagnostics``)
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from give_drake.common.contexts import own_context
from planning.robot_model import ArmModel
from planning.safety import (FilterInputs, FilterMemory, HumanPoints, PalmState, SafetyDiagnostics,
                             SafetyFilter, SafetyFilterConfig)


@dc.dataclass
class SafetyRecord:
    """What the filter did over an episode: steps, steps per fallback QP, per
    safe-stop reason its step count and first time (s), and the steps in which
    the gripper interlock held a release back (the TCP outside the release
    funnel over an open palm) with the first such time (s), and the steps in which
    it held a closing back (part of the person between the finger pads)."""

    steps: int = 0
    fallback_steps: dict = dc.field(default_factory=dict)
    safe_stops: dict = dc.field(default_factory=dict)
    release_blocked_steps: int = 0
    first_release_blocked_time_s: float | None = None
    close_blocked_steps: int = 0

    def add(self, diagnostics: SafetyDiagnostics, time: float) -> None:
        self.steps += 1
        if diagnostics.gripper_blocked:
            self.release_blocked_steps += 1
            if self.first_release_blocked_time_s is None:
                self.first_release_blocked_time_s = round(time, 3)
        self.close_blocked_steps += bool(diagnostics.gripper_close_blocked)
        if diagnostics.fallback:
            self.fallback_steps[diagnostics.fallback] = self.fallback_steps.get(diagnostics.fallback, 0) + 1
        reason = diagnostics.safe_stop_reason
        if reason:
            entry = self.safe_stops.setdefault(reason, {"steps": 0, "first_time_s": round(time, 3)})
            entry["steps"] += 1


class SafetyFilterSystem(LeafSystem):
    def __init__(self, arm: ArmModel, config: SafetyFilterConfig | None = None):
        super().__init__()
        self.filter = SafetyFilter(arm, config or SafetyFilterConfig())
        self.config = self.filter.config
        self._arm_command = self.DeclareVectorInputPort("arm_command", 18)
        self._arm_state = self.DeclareVectorInputPort("arm_state", 12)
        self._gripper_command = self.DeclareVectorInputPort("gripper_command", 1)
        self._gripper_state = self.DeclareVectorInputPort("gripper_state", 1)
        self._human = self.DeclareAbstractInputPort("human_points", AbstractValue.Make(HumanPoints()))
        self._palm = self.DeclareAbstractInputPort("palm", AbstractValue.Make(PalmState()))
        self._delivering = self.DeclareVectorInputPort("delivering", 1)
        self._memory = self.DeclareAbstractState(AbstractValue.Make(FilterMemory()))
        self._diagnostics = self.DeclareAbstractState(AbstractValue.Make(SafetyDiagnostics()))
        self._record = self.DeclareAbstractState(AbstractValue.Make(SafetyRecord()))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.config.dt, 0.0, self._update)
        state_only = {self.abstract_state_ticket(self._memory)}
        self.DeclareVectorOutputPort("arm_desired_state", 12, self._calc_arm,
                                     prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("gripper_desired", 1, self._calc_gripper,
                                     prerequisites_of_calc=state_only)
        self.DeclareAbstractOutputPort(
            "diagnostics", lambda: AbstractValue.Make(SafetyDiagnostics()), self._calc_diagnostics,
            prerequisites_of_calc={self.abstract_state_ticket(self._diagnostics)})

    # ----------------------------------------------------------- events
    def _initialize(self, context, state):
        x = self._arm_state.Eval(context)
        width = float(self._gripper_state.Eval(context)[0]) if self._gripper_state.HasValue(context) else 0.0
        if not np.all(np.isfinite(x)):
            raise ValueError("SafetyFilterSystem: arm_state is not finite at initialisation")
        memory = FilterMemory(np.array(x[:6]), np.array(x[6:]), width if np.isfinite(width) else 0.0, True)
        state.get_mutable_abstract_state(int(self._memory)).set_value(memory)
        self.filter.restart_solvers()     # the QPs' warm starts are a cache outside the context

    def _update(self, context, state):
        memory = context.get_abstract_state(int(self._memory)).get_value()
        output, memory = self.filter.compute(memory, self._inputs(context, memory))
        state.get_mutable_abstract_state(int(self._memory)).set_value(memory)
        state.get_mutable_abstract_state(int(self._diagnostics)).set_value(output.diagnostics)
        record = state.get_mutable_abstract_state(int(self._record)).get_mutable_value()
        record.add(output.diagnostics, context.get_time())

    def _inputs(self, context, memory: FilterMemory) -> FilterInputs:
        def optional_vector(port, default):
            return port.Eval(context) if port.HasValue(context) else default

        hold = np.concatenate([memory.q, np.zeros(12)])
        return FilterInputs(
            arm_command=optional_vector(self._arm_command, hold),
            arm_state=self._arm_state.Eval(context),
            gripper_command=float(optional_vector(self._gripper_command, [memory.gripper])[0]),
            gripper_state=float(optional_vector(self._gripper_state, [memory.gripper])[0]),
            human=self._human.Eval(context) if self._human.HasValue(context) else HumanPoints(),
            palm=self._palm.Eval(context) if self._palm.HasValue(context) else PalmState(),
            delivering=float(optional_vector(self._delivering, [0.0])[0]))

    def record(self, context) -> dict:
        """The episode's ``SafetyRecord`` as a dict (module docstring); accepts this
        system's context or the root context of a diagram holding it."""
        context = own_context(self, context)
        return dc.asdict(context.get_abstract_state(int(self._record)).get_value())

    # ---------------------------------------------------------- outputs
    def _memory_of(self, context) -> FilterMemory:
        return context.get_abstract_state(int(self._memory)).get_value()

    def _calc_arm(self, context, output):
        memory = self._memory_of(context)
        output.SetFromVector(np.concatenate([memory.q, memory.v]))

    def _calc_gripper(self, context, output):
        output.SetFromVector([self._memory_of(context).gripper])

    def _calc_diagnostics(self, context, output):
        output.set_value(context.get_abstract_state(int(self._diagnostics)).get_value())
