"""Group a sampling profile of an episode by the system that spent the time.

A sample is one stack of the main thread (py-spy ``--native --idle -f raw``:
``frame;frame;...;leaf COUNT``, root first), so its count is wall time on
that thread, waiting included (the renderer's llvmpipe threads do the
rasterising while the main thread waits for them).  Each sample goes to

* a **phase** -- ``simulation`` (inside ``episode.advance``), ``outputs``
  (writing the run folder after it) or ``start-up`` (imports, diagram build,
  everything else) -- by the first marker frame from the root; and
* within the simulation, a **group**: ``rendering`` when any frame is the
  camera's (RgbdSensor, the VTK engine, Mesa), everything under a render call
  included (the scene graph's pose update for it); otherwise the system whose
  code is nearest the leaf: the first frame, walking from the leaf towards the
  root, that a rule of ``GROUP_RULES`` claims (a Python system's call into
  the plant's kinematics is ``physics``).  Frames no rule claims (numpy, torch, libc,
  pybind glue, Drake's event dispatch and caches, the project's Drake-free
  ``planning`` package) are "weak": they count for the system that called
  them, so a Python system's input-port reads, copies and the planning
  library it calls are that system's self time.  A sample whose frames are
  all weak is Drake's own ``framework`` time (event dispatch between
  systems).

Shares (group / simulation total) are what to compare between runs: they
hold on a shared machine where absolute times do not.
"""

from __future__ import annotations

import collections
import dataclasses as dc
from pathlib import Path

RENDERING = "rendering"
RENDERING_PATTERNS = ("render_vtk", "RenderEngineVtk", "libvtk", "swrast", "libGL", "llvmpipe",
                      "libgallium", "RgbdSensor", "RenderEngine", "RenderColorImage",
                      "RenderDepthImage", "RenderLabelImage")
# (group, frame substrings): the first rule with a substring in a frame wins,
# so the more specific patterns (Meshcat under drake::geometry) come first.
GROUP_RULES = (
    ("recording", ("give_drake/diagram/image_recorder.py", "give_drake/diagram/give_recorder.py",
                   "give_drake/diagram/head_video.py", "give_drake/diagram/give_record.py",
                   "MeshcatVisualizer", "drake::geometry::Meshcat", "drake::geometry::internal::"
                   "Meshcat")),
    ("physics", ("drake::multibody", "drake::geometry", "libfcl", "fcl::", "libccd")),
    ("perception", ("give_drake/perception/",)),
    ("prompt", ("give_drake/prompt/",)),
    ("policy", ("give_drake/policy/",)),
    ("smoother", ("give_drake/control/chunk_smoother_system.py",)),
    ("safety filter", ("give_drake/control/safety_filter_system.py",
                       "give_drake/control/human_for_safety.py",
                       "give_drake/control/safety_signals.py")),
    ("monitor", ("give_drake/monitoring/",)),
    ("human actor", ("give_drake/station/human_actor.py", "give_drake/station/human_model.py")),
    ("command mux", ("give_drake/station/robot_command.py",)),
)
# The physics group's samples by part: the first part with a pattern in any frame.
PHYSICS_PARTS = (
    ("contact geometry", ("ComputeContactSurfaces", "ProximityEngine", "Hydroelastic",
                          "SurfaceVolumeIntersector", "ComputePointPair", "CalcContactSurfaces",
                          "CalcPointPair", "CalcDiscreteContactPairs", "FindCollisionCandidates")),
    ("SAP iterations", ("SapSolver<double>::Solve", "SapSolver<double>::Calc",
                        "SapSolver<double>::Perform", "SapSolver<double>::Eval")),
    ("SAP model set-up", ("SapDriver", "SapModel", "SapSolver<double>::Set")),
    ("geometry pose update", ("PoseUpdate",)),
)
FRAMEWORK = "framework"
SIMULATION_MARKER = "advance (give_drake/diagram/episode.py"
OUTPUTS_MARKER = "_write_outputs (give_drake/diagram/episode.py"
MAIN_THREAD_MARKER = "give_drake/simulate.py"


@dc.dataclass
class ProfileSummary:
    """Sample counts of one profile: per phase, and per group of the simulation."""

    phases: dict[str, int]
    groups: dict[str, int]
    top_functions: list[tuple[str, int]]  # "group: leaf function" -> samples (self time)
    samples_per_s: float
    physics_parts: dict[str, int] = dc.field(default_factory=dict)
    state_copies: int = 0                 # samples under AbstractValues::SetFrom (any group)

    @property
    def simulation_samples(self) -> int:
        return self.phases.get("simulation", 0)

    def shares(self) -> dict[str, float]:
        """Each group's share of the simulation's samples (0..1), largest first."""
        total = max(1, self.simulation_samples)
        return {g: n / total for g, n in sorted(self.groups.items(), key=lambda kv: -kv[1])}

    def seconds(self, samples: int) -> float:
        return samples / self.samples_per_s


def parse_raw(lines) -> list[tuple[list[str], int]]:
    """py-spy's raw (collapsed) lines -> [(frames root first, count)]."""
    stacks = []
    for line in lines:
        line = line.rstrip("\n")
        stack, _, count = line.rpartition(" ")
        if stack and count.isdigit():
            stacks.append((stack.split(";"), int(count)))
    return stacks


def phase_of(frames: list[str]) -> str:
    for frame in frames:
        if frame.startswith(SIMULATION_MARKER):
            return "simulation"
        if frame.startswith(OUTPUTS_MARKER):
            return "outputs"
    return "start-up"


def group_of(frames: list[str]) -> tuple[str, str]:
    """(group, the frame that decided it) for one stack, root first."""
    for frame in frames:
        if any(p in frame for p in RENDERING_PATTERNS):
            return RENDERING, frame
    for frame in reversed(frames):
        for group, patterns in GROUP_RULES:
            if any(p in frame for p in patterns):
                return group, frame
    return FRAMEWORK, frames[-1] if frames else ""


def physics_part(frames: list[str]) -> str:
    for part, patterns in PHYSICS_PARTS:
        if any(p in f for p in patterns for f in frames):
            return part
    return "kinematics, dynamics, other"


def _short(frame: str) -> str:
    """``func (file:line)`` -> ``func (file)``: lines of one function add up."""
    name, _, where = frame.partition(" (")
    return f"{name} ({where.split(':')[0].rstrip(')')})" if where else name


def summarize(stacks, samples_per_s: float, top: int = 25) -> ProfileSummary:
    """Phases and simulation groups of the main thread's samples."""
    phases = collections.Counter()
    groups = collections.Counter()
    frames_count = collections.Counter()
    parts = collections.Counter()
    copies = 0
    for frames, count in stacks:
        if not any(MAIN_THREAD_MARKER in f for f in frames):
            continue
        phase = phase_of(frames)
        phases[phase] += count
        if phase != "simulation":
            continue
        group, _ = group_of(frames)
        groups[group] += count
        frames_count[f"{group}: {_short(frames[-1])}"] += count
        if group == "physics":
            parts[physics_part(frames)] += count
        if any("AbstractValues::SetFrom" in f for f in frames):
            copies += count
    return ProfileSummary(dict(phases), dict(groups), frames_count.most_common(top),
                          samples_per_s, dict(parts), copies)


def summarize_file(path: Path, samples_per_s: float, top: int = 25) -> ProfileSummary:
    with open(path) as f:
        return summarize(parse_raw(f), samples_per_s, top)


def markdown_table(summaries: dict[str, ProfileSummary]) -> str:
    """One row per group, one share column per profile (e.g. cameras on / off)."""
    names = list(summaries)
    groups = []
    for s in summaries.values():
        groups += [g for g in s.shares() if g not in groups]
    lines = ["| group | " + " | ".join(f"{n} share" for n in names) + " |",
             "| --- |" + " --- |" * len(names)]
    for g in groups:
        cells = [f"{100 * s.shares().get(g, 0.0):.1f}%" for s in summaries.values()]
        lines.append(f"| {g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
